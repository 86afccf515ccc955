"""Entry point of :mod:`dragaware.experiments.fig2b`: ``python experiments/fig2b.py --help``."""

from dragaware.experiments.fig2b import main

if __name__ == "__main__":
    main()
