"""Entry point of :mod:`dragaware.experiments.ocp_comparison`: ``python experiments/ocp_comparison.py --help``."""

from dragaware.experiments.ocp_comparison import main

if __name__ == "__main__":
    main()
