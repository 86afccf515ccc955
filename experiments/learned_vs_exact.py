"""Entry point of :mod:`dragaware.experiments.learned_vs_exact`: ``python experiments/learned_vs_exact.py --help``."""

from dragaware.experiments.learned_vs_exact import main

if __name__ == "__main__":
    main()
