"""The README runs as written: its Python example and every command block, from a copy of the
repository's examples folder (so nothing is written into the repository), long commands as the
quick variants the README gives beside them."""

import shlex
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks(language: str) -> list[str]:
    """The bodies of the README's fenced blocks opened with ```language (fences paired in order)."""
    out, body, opened = [], None, None
    for line in README.splitlines():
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


def test_readme_quick_variants_belong_to_their_commands():
    for block in _blocks(""):
        for shown, run in _commands(block):
            if run != shown:  # the same program and subcommand, writing the same kind of output
                assert shlex.split(run, comments=True)[:2] == shlex.split(shown, comments=True)[:2] or shown.startswith("make "), (shown, run)


def test_readme_command_blocks_run_as_written(tmp_path):
    """Every command block, in order, from a copy of examples/ (later blocks use what earlier ones
    wrote); ``make`` targets are checked by a dry run (``make test`` cannot run inside itself)."""
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    bin_dir = Path(sys.executable).parent
    ran = []
    for block in _blocks(""):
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
    for name in ("out/plan.json", "out/plan.csv", "out/log.csv", "out/summary.json", "plan.json", "plan.csv",
                 "models/rho_0.1/model.json", "out/bundled/paper/rho_0/model.json", "out/reproduce/summary.json"):
        assert (tmp_path / name).is_file(), name
