"""The README runs as written: its Python example and every command block, and the guide pages'
command blocks after it in the order a reader meets them, from a copy of the repository's examples
folder (so nothing is written into the repository), long commands as the quick variants given beside
them."""

import shlex
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
# the guide's pages with command blocks, in reading order (later blocks use what earlier ones wrote)
GUIDE = ("install", "data", "learned_penalty", "planning", "ocp", "robustness", "reproduction")


def test_the_readme_is_short():
    assert len(README.splitlines()) < 120


def _blocks(language: str, text: str = README) -> list[str]:
    """The bodies of a page's fenced blocks opened with ```language (fences paired in order)."""
    out, body, opened = [], None, None
    for line in text.splitlines():
        if line.startswith("```"):
            if body is None:
                body, opened = [], line[3:].strip()
            else:
                if opened == language:
                    out.append("\n".join(body) + "\n")
                body = None
        elif body is not None:
            body.append(line)
    return out


def test_readme_example_keyframes_are_the_examples_file():
    import json

    shown = json.loads(_blocks("json")[0])
    assert shown == json.loads((ROOT / "examples" / "keyframes.json").read_text())


def test_readme_python_example_runs(tmp_path):
    code = _blocks("python")[0]
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    import dragaware as da

    plan = da.Plan.load(tmp_path / "plan.json")  # a whole plan whose spline passes its own keyframes
    header, *rows = (tmp_path / "plan.csv").read_text().splitlines()
    assert header.startswith("Duration,x^0,") and len(rows) == len(plan.durations)
    assert [float(r.split(",")[0]) for r in rows] == plan.durations.tolist()


QUICK = "#   quick: "


def _commands(block: str) -> list[tuple[str, str]]:
    """(command as shown, command to run) for each command of a block: a long command followed by a
    ``#   quick: COMMAND`` line runs as its quick variant."""
    out = []
    for line in block.splitlines():
        if line.startswith(QUICK):
            assert out, "a quick variant with no command above it"
            out[-1] = (out[-1][0], line[len(QUICK):])
        elif line.strip() and not line.lstrip().startswith("#"):
            out.append((line, line))
    return out


def _command_blocks() -> list[str]:
    """The README's command blocks, then each guide page's, in reading order."""
    pages = [README] + [(ROOT / "docs" / "guide" / f"{name}.md").read_text() for name in GUIDE]
    return [block for text in pages for block in _blocks("", text)]


def test_readme_quick_variants_belong_to_their_commands():
    for block in _command_blocks():
        for shown, run in _commands(block):
            if run != shown:  # the same program and subcommand, writing the same kind of output
                assert shlex.split(run, comments=True)[:2] == shlex.split(shown, comments=True)[:2] or shown.startswith("make "), (shown, run)


def test_readme_command_blocks_run_as_written(tmp_path):
    """Every command block of the README and the guide, in order, from a copy of examples/ (later
    blocks use what earlier ones wrote); ``make`` targets are checked by a dry run (``make test``
    cannot run inside itself)."""
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    bin_dir = Path(sys.executable).parent
    ran = []
    for block in _command_blocks():
        for shown, line in _commands(block):
            argv = shlex.split(line, comments=True)
            if argv[0] == "make":
                proc = subprocess.run(["make", "-n", "-C", str(ROOT), *argv[1:]], capture_output=True, text=True, timeout=60)
            else:
                exe = str(bin_dir / argv[0]) if argv[0] == "dragaware" else sys.executable if argv[0] == "python" else argv[0]
                proc = subprocess.run([exe, *argv[1:]], cwd=tmp_path, capture_output=True, text=True, timeout=600)
            assert proc.returncode == 0, (line, proc.stderr[-2000:])
            ran.append(argv[:2])
    assert ["dragaware", "ocp"] in ran and ["dragaware", "reproduce"] in ran
    for name in ("out/mine/report.md", "out/mine/path_3d.png", "out/mine/plan.json", "out/mine/plan.csv", "out/mine/log.csv",
                 "out/mine/summary.json", "out/plan.json", "out/plan.csv", "plan.json",
                 "models/rho_0.1/model.json", "out/bundled/paper/rho_0/model.json", "out/reproduce/summary.json"):
        assert (tmp_path / name).is_file(), name


def test_the_readme_and_the_front_page_show_the_one_generated_headline():
    from dragaware.experiments import headline

    expect = headline.generated()
    for page in headline.PAGES:
        assert headline.block_of((ROOT / page).read_text()) == expect, f"{page}: run python -m dragaware.experiments.headline --write"
