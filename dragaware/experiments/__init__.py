"""The experiments behind the paper's figures and our comparison tables, one module per result.

Each module has a function that ``dragaware reproduce`` calls and a ``main()`` that the thin scripts
in the repository's ``experiments/`` folder run (``python experiments/NAME.py --help``).
"""
