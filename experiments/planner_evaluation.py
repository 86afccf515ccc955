"""Entry point of :mod:`dragaware.experiments.planner_evaluation`: ``python experiments/planner_evaluation.py --help``."""

from dragaware.experiments.planner_evaluation import main

if __name__ == "__main__":
    main()
