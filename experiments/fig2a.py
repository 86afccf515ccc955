"""Entry point of :mod:`dragaware.experiments.fig2a`: ``python experiments/fig2a.py --help``."""

from dragaware.experiments.fig2a import main

if __name__ == "__main__":
    main()
