"""Entry point of :mod:`dragaware.experiments.relaxation_limit`: ``python experiments/relaxation_limit.py --help``."""

from dragaware.experiments.relaxation_limit import main

if __name__ == "__main__":
    main()
