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
    expected = source.count("plotstyle.show(")
    shown = len(re.findall(r'<img[^>]*src="data:image/png;base64', html))  # the notebook's own outputs
    assert shown >= expected, f"{name}: {shown} figures on the page, {expected} plotstyle.show() in the source"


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


def _images_shown(page: Path) -> list[Path]:
    """The image files a built page embeds by relative path, resolved against the page's folder."""
    html = page.read_text(encoding="utf-8")
    return [(page.parent / src).resolve() for src in re.findall(r'<img[^>]*src="(?!data:|https?:)([^"]+)"', html)]


@pytest.mark.skipif(not (SITE / "index.html").exists(), reason="the site is not built (make docs)")
def test_the_front_page_shows_one_picture_and_one_table():
    page = SITE / "index.html"
    images = _images_shown(page)
    assert len(images) == 1 and images[0].is_file(), images
    assert page.read_text(encoding="utf-8").count("<table") == 1


@pytest.mark.skipif(not (SITE / "index.html").exists(), reason="the site is not built (make docs)")
@pytest.mark.parametrize("name, source", [("paper", ROOT / "results" / "README.md"),
                                          ("experiments", ROOT / "experiments" / "results" / "README.md")])
def test_the_results_pages_show_their_figures(name, source):
    page = SITE / "results" / name / "index.html"
    images = _images_shown(page)
    assert len(images) == source.read_text().count("![") > 0
    assert all(p.is_file() and p.stat().st_size > 0 for p in images), images


def test_the_roles_hook_shows_code_and_links_documented_objects():
    import importlib.util

    spec = importlib.util.spec_from_file_location("sphinx_roles", ROOT / "docs" / "hooks" / "sphinx_roles.py")
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    page = ('<h2 id="dragaware.planners.verdict.verified_choice">x</h2><p>:func:<code>~dragaware.planners.verdict.verified_choice</code>, '
            ":mod:<code>dragaware.sim</code>, :func:<code>.verdict.verified_choice</code></p>")
    out = hook.link_roles(page)
    assert ":func:" not in out and ":mod:" not in out
    assert out.count('<a href="#dragaware.planners.verdict.verified_choice"><code>') == 2
    assert "<code>verified_choice</code>" in out and "<code>dragaware.sim</code>" in out  # not documented: no link


@pytest.mark.skipif(not (SITE / "index.html").exists(), reason="the site is not built (make docs)")
def test_the_api_page_shows_no_raw_cross_reference_role():
    html = (SITE / "api" / "index.html").read_text(encoding="utf-8")
    assert not re.search(r":(func|mod|class|meth|data|attr|obj):<code>", html)


@pytest.mark.skipif(not (SITE / "index.html").exists(), reason="the site is not built (make docs)")
def test_no_page_runs_a_list_into_its_paragraph():
    """A Markdown list needs a blank line before it; without one the items render inside the paragraph."""
    for page in SITE.rglob("index.html"):
        html = page.read_text(encoding="utf-8")
        paragraphs = re.findall(r"<p>(.*?)</p>", re.sub(r"<(pre|code)\b.*?</\1>", "", html, flags=re.S), re.S)
        runs = [p[:80] for p in paragraphs if re.search(r"\n(- |\* )\S", p)]
        assert not runs, (page.relative_to(SITE), runs)


@pytest.mark.skipif(not (SITE / "index.html").exists(), reason="the site is not built (make docs)")
def test_no_page_shows_an_escaped_pipe_or_a_raw_equation_label():
    """A table cell's ``\\|`` renders as a backslash and a bar on the site; the paper's equations are
    cited by their numbers, not their LaTeX labels."""
    for page in SITE.rglob("index.html"):
        text = re.sub(r"<[^>]+>", "", page.read_text(encoding="utf-8"))
        assert "\\|" not in text, (page.relative_to(SITE), "an escaped pipe")
        labels = re.findall(r"eq\.\s+[a-z]+(?:-[a-z]+)+", text)  # a line break may follow "eq."
        assert not labels, (page.relative_to(SITE), labels)


def _pngs_on(page: Path):
    """(name, PIL image, the width in CSS px the page gives it at most) of every PNG a built page
    shows: by relative path in the text column, or inline in a notebook cell's output."""
    import base64
    import io

    from PIL import Image

    from dragaware import plotstyle

    html = page.read_text(encoding="utf-8")
    for k, data in enumerate(re.findall(r'<img[^>]*src="data:image/png;base64,([^"]+)"', html)):
        yield f"inline figure {k + 1}", Image.open(io.BytesIO(base64.b64decode(data))), plotstyle.NOTEBOOK_COLUMN_PX
    for path in _images_shown(page):
        if path.suffix == ".png":
            yield path.name, Image.open(path), plotstyle.SITE_COLUMN_PX


@pytest.mark.skipif(not (SITE / "index.html").exists(), reason="the site is not built (make docs)")
def test_no_figure_shows_text_smaller_than_9_pt_at_the_sites_width():
    from dragaware import plotstyle

    small, seen = [], 0
    for page in SITE.rglob("index.html"):
        for name, im, column_px in _pngs_on(page):
            seen += 1
            where = f"{page.relative_to(SITE).parent}: {name}"
            if plotstyle.TEXT_KEY not in im.info:
                small.append(f"{where} does not record its text size (save it with dragaware.io.save_figure)")
                continue
            shown = plotstyle.display_text_pt(float(im.info[plotstyle.TEXT_KEY]), im.size[0], im.info["dpi"][0], column_px)
            if shown < plotstyle.MIN_DISPLAY_PT - 1e-6:
                small.append(f"{where}: smallest text {shown:.1f} pt at the site's width")
    assert seen >= 20, f"only {seen} figures found on the site"
    assert not small, "\n".join(small)
