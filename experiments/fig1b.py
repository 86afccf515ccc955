"""Entry point of :mod:`dragaware.experiments.fig1b`: ``python experiments/fig1b.py --help``."""

from dragaware.experiments.fig1b import main

if __name__ == "__main__":
    main()
