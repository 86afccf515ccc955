"""The experiments' figures drawn again from the results files in the repository, in the project's
style: each PNG records a smallest text that stays at least 9 pt at the site's width."""

from pathlib import Path

import pytest

from dragaware import plotstyle
from dragaware.experiments.redraw import FIGURES, redraw

ROOT = Path(__file__).resolve().parents[1]


def test_the_figures_with_saved_data_are_drawn_again_readable(tmp_path):
    from PIL import Image

    done = redraw(["controller_vs_planner", "model_mismatch", "relaxation_limit"], ROOT / "experiments" / "results", tmp_path)
    for name, path in done.items():
        im = Image.open(path)
        shown = plotstyle.display_text_pt(float(im.info[plotstyle.TEXT_KEY]), im.size[0], im.info["dpi"][0])
        assert shown >= plotstyle.MIN_DISPLAY_PT, (name, shown)


def test_a_results_file_without_the_figures_data_is_skipped_with_the_reason(tmp_path):
    (tmp_path / FIGURES["learned_vs_exact"][0]).write_text('{"rows": []}')
    done = redraw(["learned_vs_exact"], tmp_path, tmp_path)
    assert "has no 'ratios'" in done["learned_vs_exact"] and not (tmp_path / FIGURES["learned_vs_exact"][1]).exists()


def test_an_unknown_figure_is_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="no figure called nope; the figures: controller_vs_planner"):
        redraw(["nope"])
