"""One look for the project's figures: each method keeps its colour from one figure to the next,
and the text stays readable at the width the site shows a figure.

A figure that draws methods takes their colours from :func:`colour`, so this module is the one
place a method's colour is named. :func:`apply` sets matplotlib's font sizes for figures drawn at
:data:`WIDTH_IN` inches, the width at which the site shows them about full size.
"""

from __future__ import annotations

WIDTH_IN = 7.0  # inches: figures this wide are shown at about their own size on the site's pages
COLOURS = {  # by method (a planner, or a planner and a controller)
    "minsnap": "#1f77b4",  # blue
    "minsnap+drag": "#17becf",  # cyan: min-snap flown by the drag-compensated controller
    "pgd": "#2ca02c",  # green: the learned planner, verified (the default)
    "pgd-model-only": "#9467bd",  # purple: verified on the model alone
    "ipopt": "#ff7f0e",  # orange
    "exact": "#d62728",  # red
    "nmpc": "#8c564b",  # brown
    "paper": "#7f7f7f",  # grey: the paper's recipe
}
REFERENCE_LINE = "0.6"  # grey of reference lines (keyframe times, bounds), always labelled


def colour(method: str) -> str:
    """The colour of a method (a key of :data:`COLOURS`); KeyError names the known ones."""
    try:
        return COLOURS[method]
    except KeyError:
        raise KeyError(f"no colour for {method!r}; the methods: {', '.join(COLOURS)}") from None


def apply() -> None:
    """Font sizes for figures :data:`WIDTH_IN` wide: 10 pt text, 9 pt ticks and legends."""
    import matplotlib as mpl

    mpl.rcParams.update({"font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10, "xtick.labelsize": 9,
                         "ytick.labelsize": 9, "legend.fontsize": 9, "figure.titlesize": 11})
