"""Entry point of :mod:`dragaware.experiments.controller_vs_planner`: ``python experiments/controller_vs_planner.py --help``."""

from dragaware.experiments.controller_vs_planner import main

if __name__ == "__main__":
    main()
