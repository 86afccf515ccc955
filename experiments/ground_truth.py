"""Entry point of :mod:`dragaware.experiments.ground_truth`: ``python experiments/ground_truth.py --help``."""

from dragaware.experiments.ground_truth import main

if __name__ == "__main__":
    main()
