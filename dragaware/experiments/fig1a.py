"""Figure 1a: the showcase flown on min-snap and on our plan, both with the SE(3) controller.

3D paths (references dotted, flights solid) and x, y, z, yaw against time with the keyframes
marked; see :mod:`.showcase` for how the test set is chosen. Writes fig1a.png, fig1a.pdf, fig1a.json.

    .venv/bin/python experiments/fig1a.py [--size full|quick|tiny] [--out DIR]
"""

from __future__ import annotations

from .cli_common import figure_main
from .paper_setup import FULL, TEXT, Profile, RunSize
from .showcase import write_path_figure


def _title(sc) -> str:
    return f"Figure 1a: min-snap and ours, both flown by SE(3), on test set {sc.index}"


def run(out="out/reproduce", size: RunSize = FULL, models: dict | None = None, profile: Profile = TEXT) -> dict:
    return write_path_figure("fig1a", "minsnap", _title, out, size, models, profile)


def main(argv=None):
    figure_main(run, __doc__, argv)


if __name__ == "__main__":
    main()
