"""Entry point of :mod:`dragaware.experiments.tables`: ``python experiments/tables.py --help``."""

from dragaware.experiments.tables import main

if __name__ == "__main__":
    main()
