"""Figure 1b: the showcase's min-snap reference flown by the drag-compensated controller (``se3-drag``)
beside our plan flown by the plain SE(3) controller.

Same layout as figure 1a. Writes fig1b.png, fig1b.pdf, fig1b.json.

    .venv/bin/python experiments/fig1b.py [--size full|quick|tiny] [--out DIR]
"""

from __future__ import annotations

from .cli_common import figure_main
from .paper_setup import FULL, RunSize
from .showcase import write_path_figure


def _title(sc) -> str:
    return (f"test set {sc.index}: min-snap + se3-drag position error "
            f"{sc.flights['minsnap+drag'].position_error:.2f} m^2, saturated {sc.flights['minsnap+drag'].saturated_fraction:.0%}; "
            f"ours (SE(3)) {sc.flights['ours'].position_error:.2f} m^2")


def run(out="out/reproduce", size: RunSize = FULL, models: dict | None = None) -> dict:
    return write_path_figure("fig1b", "minsnap+drag", _title, out, size, models)


def main(argv=None):
    figure_main(run, __doc__, argv)


if __name__ == "__main__":
    main()
