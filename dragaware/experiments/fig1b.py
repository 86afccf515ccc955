"""Figure 1b: the showcase's min-snap reference flown by the drag-compensated controller (``se3-drag``)
beside our plan flown by the plain SE(3) controller.

Same layout as figure 1a. Writes fig1b.png, fig1b.pdf, fig1b.json.

    .venv/bin/python experiments/fig1b.py [--size full|quick|tiny] [--out DIR]
"""

from __future__ import annotations

from .cli_common import figure_main
from .paper_setup import FULL, TEXT, Profile, RunSize
from .showcase import write_path_figure


def _title(sc) -> str:
    return f"Figure 1b: min-snap flown by the drag-compensated SE(3),\nours by SE(3), on test set {sc.index}"


def run(out="out/reproduce", size: RunSize = FULL, models: dict | None = None, profile: Profile = TEXT) -> dict:
    return write_path_figure("fig1b", "minsnap+drag", _title, out, size, models, profile)


def main(argv=None):
    figure_main(run, __doc__, argv)


if __name__ == "__main__":
    main()
