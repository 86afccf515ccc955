"""The experiments behind the paper's figures and our comparison tables, one module per result.

Each module has a function that ``dragaware reproduce`` calls and a ``main()`` that the thin scripts
in the repository's ``experiments/`` folder run (``python experiments/NAME.py --help``).
"""

# The experiments measure every planner against the exact planner as the bound, so they plan it with
# the optimiser that searches longest (BFGS from two starts, to the end), not the faster default
EXACT_OPTIMIZER = "bfgs-thorough"
