"""Figure 1a: the showcase flown on min-snap and on our plan, both with the SE(3) controller.

3D paths (references dotted, flights solid) and x, y, z, yaw against time with the keyframes
marked; see :mod:`.showcase` for how the test set is chosen. Writes fig1a.png, fig1a.pdf, fig1a.json.

    .venv/bin/python experiments/fig1a.py [--size full|quick|tiny] [--out DIR]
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
    title = (f"test set {sc.index}: min-snap (SE(3)) position error {f['minsnap'].position_error:.2f} m^2, "
             f"saturated {f['minsnap'].saturated_fraction:.0%}; ours {f['ours'].position_error:.2f} m^2, "
             f"saturated {f['ours'].saturated_fraction:.0%}")
    files = save_figure(path_figure(sc, "minsnap", title), out, "fig1a")
    res = dict(summary(sc), files=files)
    write_json(out / "fig1a.json", res)
    return res


def main(argv=None):
    figure_main(run, __doc__, argv)


if __name__ == "__main__":
    main()
