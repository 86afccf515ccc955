"""The built site (``make docs``, which runs this file after building): every tutorial page shows its
figures and typesets its equations. Skipped when the site has not been built (``make test`` alone
does not build it); the math hook's own test always runs."""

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


@pytest.mark.skipif(not (SITE / "index.html").exists(), reason="the site is not built (make docs)")
@pytest.mark.parametrize("name", TUTORIALS)
def test_every_tutorial_page_typesets_its_equations(name):
    html = (SITE / "tutorials" / name / "index.html").read_text(encoding="utf-8")
    source = (ROOT / "docs" / "tutorials" / f"{name}.py").read_text()
    assert source.count("$$") >= 2, f"{name} has no displayed equation"
    assert "<math" in html, f"{name}: no MathML on the page"
    visible = re.sub(r"<(pre|code|script|style)\b.*?</\1>", "", html, flags=re.S | re.I)
    assert "$$" not in visible, f"{name}: an equation left as LaTeX source"


def test_the_math_hook_typesets_outside_code_only():
    import importlib.util

    spec = importlib.util.spec_from_file_location("mathml", ROOT / "docs" / "hooks" / "mathml.py")
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    out = hook.typeset("<p>$c^\\top H c$ and $$J = x$$, <code>$kept$</code>, costs $5 each</p>")
    assert out.count("<math") == 2 and 'display="block"' in out and "<code>$kept$</code>" in out and "$5 each" in out
