"""Entry point of :mod:`dragaware.experiments.model_quality`: ``python experiments/model_quality.py --help``."""

from dragaware.experiments.model_quality import main

if __name__ == "__main__":
    main()
