"""The README's first steps run as written: its Python example and its first command block on the
example keyframes (from a copy of the repository's examples folder, so nothing is written into the
repository)."""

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
    assert (tmp_path / "plan.json").is_file() and (tmp_path / "plan.csv").is_file()


def test_readme_first_commands_run_as_written(tmp_path):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    block = next(b for b in _blocks("") if "dragaware plan examples/keyframes.json" in b)
    commands = [line for line in block.splitlines() if line.strip()]
    bin_dir = Path(sys.executable).parent
    for line in commands:
        argv = line.split()
        exe = str(bin_dir / argv[0]) if argv[0] == "dragaware" else sys.executable if argv[0] == "python" else argv[0]
        proc = subprocess.run([exe, *argv[1:]], cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, (line, proc.stderr[-2000:])
    for name in ("out/plan.json", "out/plan.csv", "out/log.csv", "out/summary.json", "plan.json", "plan.csv"):
        assert (tmp_path / name).is_file(), name
