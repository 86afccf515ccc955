"""The command line every reproduction script shares: ``--size``, ``--profile`` and ``--out``."""

from __future__ import annotations

import argparse
import json

from .paper_setup import PROFILES, SIZES


def figure_main(run, doc: str, argv=None) -> dict:
    ap = argparse.ArgumentParser(description=doc.strip().splitlines()[0])
    ap.add_argument("--size", choices=list(SIZES), default="full",
                    help="full: 100 test sets (the paper's evaluation size); quick: 20; tiny: 3 (for tests)")
    ap.add_argument("--profile", choices=list(PROFILES), default="text",
                    help="text: the paper's text; code: the paper's code where it differs (reproduce --help)")
    ap.add_argument("--out", default="out/reproduce")
    args = ap.parse_args(argv)
    res = run(out=args.out, size=SIZES[args.size], profile=PROFILES[args.profile])
    print(json.dumps({k: v for k, v in res.items() if k != "rows"}, default=str)[:2000])
    return res
