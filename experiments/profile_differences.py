"""Entry point of :mod:`dragaware.experiments.profile_differences`: ``python experiments/profile_differences.py --help``."""

from dragaware.experiments.profile_differences import main

if __name__ == "__main__":
    main()
