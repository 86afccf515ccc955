"""Entry point of :mod:`dragaware.experiments.distribution_shift`: ``python experiments/distribution_shift.py --help``."""

from dragaware.experiments.distribution_shift import main

if __name__ == "__main__":
    main()
