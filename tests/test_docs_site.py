"""The built site (``make docs``, which runs this file after building): every tutorial page shows its
figures. Skipped when the site has not been built (``make test`` alone does not build it)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SITE = ROOT / "out" / "site"
TUTORIALS = sorted(p.stem for p in (ROOT / "docs" / "tutorials").glob("*.py"))


@pytest.mark.skipif(not (SITE / "index.html").exists(), reason="the site is not built (make docs)")
@pytest.mark.parametrize("name", TUTORIALS)
def test_every_tutorial_page_shows_its_figures(name):
    page = SITE / "tutorials" / name / "index.html"
    html = page.read_text(encoding="utf-8")
    source = (ROOT / "docs" / "tutorials" / f"{name}.py").read_text()
    expected = source.count("plt.show()")
    shown = len(re.findall(r'<img[^>]*src="data:image/png;base64', html))  # the notebook's own outputs
    assert shown >= expected, f"{name}: {shown} figures on the page, {expected} plt.show() in the source"


@pytest.mark.skipif(not (SITE / "index.html").exists(), reason="the site is not built (make docs)")
@pytest.mark.parametrize("name", TUTORIALS)
def test_no_tutorial_page_shows_a_widget_warning(name):
    html = (SITE / "tutorials" / name / "index.html").read_text(encoding="utf-8")
    assert "IProgress not found" not in html  # a progress bar that needs ipywidgets prints this box
