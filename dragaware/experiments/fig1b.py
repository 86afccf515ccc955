"""Figure 1b: the showcase's min-snap reference flown by the drag-compensated controller (``se3-drag``)
beside our plan flown by the plain SE(3) controller.

Same layout as figure 1a. Writes fig1b.png, fig1b.pdf, fig1b.json.

    .venv/bin/python experiments/fig1b.py [--size full|quick|tiny] [--out DIR]
"""

from __future__ import annotations

from pathlib import Path

from ..io import write_json
from .cli_common import figure_main
from .paper_setup import FULL, RunSize, save_figure, use_agg
from .showcase import path_figure, showcase, summary


def run(out="out/reproduce", size: RunSize = FULL, models: dict | None = None) -> dict:
    use_agg()
    out = Path(out)
    sc = showcase(size, models)
    f = sc.flights
    title = (f"test set {sc.index}: min-snap + se3-drag position error {f['minsnap+drag'].position_error:.2f} m^2, "
             f"saturated {f['minsnap+drag'].saturated_fraction:.0%}; ours (SE(3)) {f['ours'].position_error:.2f} m^2")
    files = save_figure(path_figure(sc, "minsnap+drag", title), out, "fig1b")
    res = dict(summary(sc), files=files)
    write_json(out / "fig1b.json", res)
    return res


def main(argv=None):
    figure_main(run, __doc__, argv)


if __name__ == "__main__":
    main()
