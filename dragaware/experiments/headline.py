"""The project's one headline table, generated from one run, for every page that shows it.

The table is the median position error of each planner's plan relative to min-snap's, and the share
of keyframe sets it improved, on the three keyframe distributions of one distribution-shift run
(``experiments/distribution_shift.py``; its results file is named in the table's last line). The
README and the site's front page hold it between ``<!-- headline -->`` and ``<!-- /headline -->``.
``--write`` puts this table there, and the tests check that both pages hold exactly it.

    .venv/bin/python -m dragaware.experiments.headline [--write]
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RUN = "experiments/results/distribution_shift_seed8400_results.json"
PAGES = ("README.md", "docs/index.md")
BEGIN, END = "<!-- headline -->", "<!-- /headline -->"
METHODS = (("minsnap", "min-snap"), ("pgd paper", "PGD, the paper's recipe for g"),
           ("pgd planner-aware", "PGD, planner-aware g (the default)"), ("exact", "exact planner (the simulated loop as g)"))
DISTRIBUTIONS = (("paper", "(a) paper's"), ("sphere", "(b) 1-3 m, any direction"), ("wide", "(c) 0.5-4 m"))


def table(run: dict, source: str = RUN) -> str:
    """The headline table (Markdown) from a distribution-shift run's results."""
    rows = {(r["distribution"], r["method"]): r for r in run["rows"]}
    head = ("| planner: median error / min-snap's; sets improved | "
            + " | ".join(name for _, name in DISTRIBUTIONS) + " |")
    lines = [head, "| --- |" + " --- |" * len(DISTRIBUTIONS)]
    for key, name in METHODS:
        cells = []
        for dist, _ in DISTRIBUTIONS:
            r = rows[dist, key]
            cell = "1" if key == "minsnap" else f"{r['median_ratio']:.3f}; {100 * r['fraction_improved']:.1f}%"
            cells.append(f"**{cell}**" if key == "pgd planner-aware" else cell)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    n = run["n"]
    lines.append("")
    lines.append(f"*{n:,} unseen keyframe sets per distribution (seed {run['seed']}), each plan flown noiselessly by the "
                 f"SE(3) loop in the project's simulator; the run: `{source}`.*")
    return "\n".join(lines) + "\n"


def generated() -> str:
    return table(json.loads((ROOT / RUN).read_text()))


def block_of(text: str) -> str | None:
    """The text between the headline markers of a page, or None where it has none."""
    m = re.search(re.escape(BEGIN) + r"\n(.*?)" + re.escape(END), text, re.S)
    return None if m is None else m.group(1)


def write() -> None:
    for page in PAGES:
        path = ROOT / page
        text = path.read_text()
        if block_of(text) is None:
            raise SystemExit(f"{page} has no {BEGIN} ... {END} block")
        new = re.sub(re.escape(BEGIN) + r"\n.*?" + re.escape(END), lambda _: f"{BEGIN}\n{generated()}{END}", text, flags=re.S)
        path.write_text(new)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"put the table into {' and '.join(PAGES)}")
    args = ap.parse_args()
    if args.write:
        write()
    else:
        print(generated(), end="")


if __name__ == "__main__":
    main()
