"""Entry point of :mod:`dragaware.experiments.weight_one`: ``python experiments/weight_one.py --help``."""

from dragaware.experiments.weight_one import main

if __name__ == "__main__":
    main()
