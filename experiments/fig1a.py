"""Entry point of :mod:`dragaware.experiments.fig1a`: ``python experiments/fig1a.py --help``."""

from dragaware.experiments.fig1a import main

if __name__ == "__main__":
    main()
