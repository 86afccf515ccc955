"""One look for the project's figures: each method keeps its colour from one figure to the next,
and the text stays readable at the width the site shows a figure.

A figure that draws methods takes their colours from :func:`colour`, and series that are not
methods (the rho values of a sweep, the rotors, x, y and z) from :func:`series`, so this module is
the one place a colour is named. :func:`apply` sets matplotlib's font sizes for figures drawn at
:data:`WIDTH_IN` inches, the width at which the site shows them about full size.

Every PNG the project writes (:func:`dragaware.io.save_figure`, :func:`show` in a notebook) carries
the size of its smallest text, in points at the figure's own size, under :data:`TEXT_KEY`; with the
image's pixel width and dpi, :func:`display_text_pt` gives that text's size on the site's page, which
the site's checks hold at :data:`MIN_DISPLAY_PT` or more.
"""

from __future__ import annotations

WIDTH_IN = 7.0  # inches: figures this wide are shown at about their own size on the site's pages
NOTEBOOK_WIDTH_IN = 6.0  # inches: the same for a tutorial's figures, whose output area is narrower
COLOURS = {  # by method: a planner, a planner and a controller other than SE(3), or a form of the OCP
    "minsnap": "#1f77b4",  # blue
    "minsnap+drag": "#17becf",  # cyan: min-snap flown by the drag-compensated SE(3) law
    "minsnap+retuned": "#aec7e8",  # light blue: min-snap flown by the retuned SE(3) gains
    "minsnap+nmpc": "#c49c94",  # light brown: min-snap flown by the NMPC on the nominal model
    "minsnap+nmpc-drag": "#8c564b",  # brown: min-snap flown by the drag-aware NMPC
    "pgd": "#2ca02c",  # green: the learned planner, verified (the default)
    "pgd-model-only": "#9467bd",  # purple: verified on the model alone
    "pgd-joint": "#c5b0d5",  # light purple: verified on the joint corners (crazyflie-joint)
    "pgd-wind": "#dbdb8d",  # light olive: verified on the corners and the wind (crazyflie-wind)
    "pgd+nmpc-drag": "#98df8a",  # light green: the learned plan flown by the drag-aware NMPC
    "ipopt": "#ff7f0e",  # orange
    "exact": "#d62728",  # red
    "exact-model-only": "#f7b6d2",  # light pink: the exact plan judged on the model alone
    "exact+retuned": "#ff9896",  # light red: the exact plan for the retuned gains, flown by them
    "paper": "#bd9e39",  # dark gold: the paper's recipe ("ours" in the reproduction of its figures)
    "paper-ipopt": "#e7cb94",  # light gold: IPOPT on the paper's recipe for g
    "ocp-grid": "#393b79",  # navy: the relaxed OCP, grid reference, quadratic gap (V_G)
    "ocp-grid-l1": "#bcbd22",  # olive: the same with the l1 gap
    "ocp-spline": "#e377c2",  # pink: the relaxed OCP, spline reference (V_S)
}
CONTROLLER_SUFFIX = {"se3": "", "se3-drag": "+drag", "se3-retuned": "+retuned", "nmpc": "+nmpc", "nmpc-drag": "+nmpc-drag"}
REFERENCE_LINE = "0.6"  # grey of reference lines (keyframe times), always labelled
INK = "black"  # lines that carry a value (ratio 1, the full OCP's optimum), and labels on the plot
LIMIT = "0.25"  # dark grey: a bound the vehicle cannot pass (rotor speed limits), always labelled
SERIES = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
          "#17becf")
TEXT_KEY = "dragaware:smallest-text-pt"  # PNG text chunk: the smallest text on the figure, points
# CSS px, read off the built site in Chromium at 1280 px (an image's clientWidth): the text column,
# and a notebook cell's output area within it; a wider image is scaled down to them
SITE_COLUMN_PX = 688
NOTEBOOK_COLUMN_PX = 584
MIN_DISPLAY_PT = 9.0  # the smallest text a figure may show on the site, points


def colour(method: str) -> str:
    """The colour of a method (a key of :data:`COLOURS`); KeyError names the known ones."""
    try:
        return COLOURS[method]
    except KeyError:
        raise KeyError(f"no colour for {method!r}; the methods: {', '.join(COLOURS)}") from None


def colour_of(plan: str, controller: str = "se3") -> str:
    """The colour of a plan (``minsnap``, ``learned``/``pgd``, ``exact``, ``exact-retuned``, ...)
    flown by a controller (``se3``, ``se3-drag``, ``se3-retuned``, ``nmpc``, ``nmpc-drag``)."""
    plan = {"learned": "pgd", "exact-retuned": "exact"}.get(plan, plan)
    suffix = CONTROLLER_SUFFIX[controller]
    return colour(plan + suffix)


def series(k: int) -> str:
    """The colour of the k-th series that is not a method (cycles through :data:`SERIES`)."""
    return SERIES[k % len(SERIES)]


def rc() -> dict:
    """The style's matplotlib settings: 10 pt text, 9 pt ticks and legends (for figures
    :data:`WIDTH_IN` wide), the :data:`SERIES` colour cycle."""
    from cycler import cycler

    return {"axes.prop_cycle": cycler(color=SERIES), "font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10,
            "xtick.labelsize": 9, "ytick.labelsize": 9, "legend.fontsize": 9, "figure.titlesize": 11}


def apply() -> None:
    """Set :func:`rc` for every later figure (scripts, the experiments, the tutorials); a library
    call that draws uses :func:`context` instead, leaving the caller's settings as they were."""
    import matplotlib as mpl

    mpl.rcParams.update(rc())


def context():
    """A ``with`` block in which figures are drawn and saved in the style (matplotlib's rc_context)."""
    import matplotlib as mpl

    return mpl.rc_context(rc())


def boxplot(ax, data, colours, **kwargs):
    """``ax.boxplot`` with each box filled in its colour (``colours``, one per box) and the medians
    in :data:`INK`; keyword arguments go to matplotlib."""
    kwargs = {"patch_artist": True, "medianprops": {"color": INK, "lw": 1.5}, **kwargs}
    out = ax.boxplot(data, **kwargs)
    for box, c in zip(out["boxes"], colours):
        box.set(facecolor=c, alpha=0.75, edgecolor=INK)
    return out


def smallest_text_pt(fig) -> float:
    """The font size, points, of the smallest visible text on a figure, drawn as it is saved
    (tick labels included); inf when it shows no text."""
    from matplotlib.text import Text

    fig.draw_without_rendering()
    sizes = [t.get_fontsize() for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]
    return min(sizes, default=float("inf"))


def png_metadata(fig) -> dict:
    """The PNG text chunks that record the figure's smallest text (see :data:`TEXT_KEY`)."""
    return {TEXT_KEY: f"{smallest_text_pt(fig):.3f}"}


def display_text_pt(text_pt: float, width_px: int, dpi: float, column_px: int = SITE_COLUMN_PX) -> float:
    """The size, points, at which text of ``text_pt`` points on an image ``width_px`` wide at
    ``dpi`` shows in a column ``column_px`` CSS px wide (an image wider than the column is scaled
    down to it; 96 CSS px to the inch)."""
    shown_px = min(width_px, column_px)
    return text_pt * (dpi / 72.0) * (shown_px / width_px) * 0.75


def show(fig, dpi: int = 100) -> None:
    """Show a figure: in a notebook (the tutorials, whose figures are :data:`NOTEBOOK_WIDTH_IN`
    wide) as a PNG that carries :data:`TEXT_KEY`, so the site's checks can read its text size;
    elsewhere as ``plt.show()`` does. Closes the figure."""
    import io

    import matplotlib.pyplot as plt

    try:
        from IPython import get_ipython
        from IPython.display import Image, display
    except ImportError:  # no IPython: a script
        get_ipython = None
    if get_ipython is not None and get_ipython() is not None and "IPKernelApp" in get_ipython().config:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", metadata=png_metadata(fig))
        plt.close(fig)
        display(Image(data=buf.getvalue(), format="png"))
        return
    plt.show()
    plt.close(fig)
