"""The figure style: one module names every colour, and each PNG records its smallest text so the
site's checks can hold it readable at the width the site shows it."""

import re
from pathlib import Path

import pytest

from dragaware import plotstyle

ROOT = Path(__file__).resolve().parents[1]
FIGURE_SOURCES = [p for folder in ("dragaware", "docs/tutorials", "examples", "experiments", "benchmarks")
                  for p in sorted((ROOT / folder).rglob("*.py"))
                  if p.name != "plotstyle.py" and ("matplotlib" in p.read_text() or "plt." in p.read_text())]
COLOUR_LITERAL = re.compile(r"""colou?rs?\s*=\s*["'(]|color=["']|["']#[0-9a-fA-F]{3,6}["']|["']tab:\w+["']|get_cmap|"""
                            r"""["']C\d["']|\bc=["']|["'][kbgrcmy]?[-:.]{1,2}[kbgrcmy]["']|["'][kbgrcmy][-:.o]{1,2}["']""")


def test_no_figure_names_a_colour_outside_the_style_module():
    named = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}" for p in FIGURE_SOURCES
             for i, line in enumerate(p.read_text().splitlines(), 1) if COLOUR_LITERAL.search(line)]
    assert not named, "colours named outside dragaware/plotstyle.py:\n" + "\n".join(named)


def test_the_colour_check_catches_the_usual_spellings():
    for line in ['ax.plot(x, y, color="red")', "ax.plot(x, y, 'r--')", 'c="#1f77b4"', 'cmap = plt.get_cmap("tab10")',
                 'ax.axhline(1, color="k")', 'ax.plot(x, "k-")', 'colours = ("tab:blue",)']:
        assert COLOUR_LITERAL.search(line), line
    for line in ['ax.plot(x, y, color=plotstyle.colour("pgd"))', 'ax.plot(x, y, ":", lw=1)', 'ax.plot(x, "o-")']:
        assert not COLOUR_LITERAL.search(line), line


def test_a_saved_png_records_its_smallest_text(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from dragaware.io import save_figure

    fig, ax = plt.subplots(figsize=(plotstyle.WIDTH_IN, 3))
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("x", fontsize=12)
    ax.tick_params(labelsize=7.5)
    ax.text(0.5, 0.5, "small", fontsize=8)
    save_figure(fig, tmp_path / "f.png", dpi=130)
    plt.close(fig)
    im = Image.open(tmp_path / "f.png")
    assert float(im.info[plotstyle.TEXT_KEY]) == pytest.approx(7.5)
    # a 7 in figure is shown at about its own size, so its text keeps about its size
    shown = plotstyle.display_text_pt(7.5, im.size[0], im.info["dpi"][0])
    assert shown == pytest.approx(7.5 * plotstyle.SITE_COLUMN_PX / (96 * plotstyle.WIDTH_IN), rel=0.02)


def test_display_size_scales_with_the_width_the_page_gives_an_image():
    assert plotstyle.display_text_pt(10, 500, 96) == pytest.approx(10)  # shown at its own size, 96 dpi: 10 pt
    assert plotstyle.display_text_pt(10, 2 * plotstyle.SITE_COLUMN_PX, 96) == pytest.approx(5)  # scaled to half


def test_a_library_figure_leaves_the_callers_matplotlib_settings_alone(tmp_path):
    import matplotlib as mpl
    from PIL import Image

    from dragaware.learned.training import plot_losses

    with mpl.rc_context({"font.size": 17.0}):
        before = dict(mpl.rcParams)
        plot_losses({"train_loss": [1.0, 0.5], "validation_loss": [1.2, 0.6]}, tmp_path / "loss.png", "t", kept_epoch=1)
        assert dict(mpl.rcParams) == before
    assert float(Image.open(tmp_path / "loss.png").info[plotstyle.TEXT_KEY]) == pytest.approx(9.0)  # drawn in the style
