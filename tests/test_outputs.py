"""Output targets: a command writes all its outputs or none, refuses targets that are not regular
files (leaving them untouched) and never overwrites its own input."""

import json
import os
import stat

import pytest

from dragaware.cli import main

KF = {"points": [[0, 0, 1], [1.5, 0.5, 1.2], [2.5, -0.5, 1.0], [3.5, 0.5, 1.5]]}


@pytest.fixture
def here(tmp_path, monkeypatch):
    (tmp_path / "kf.json").write_text(json.dumps(KF))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _refused(capsys, argv):
    """Exit 2 and exactly one 'error:' line, no traceback."""
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


def _listing(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize("target", ["", ".", "..", "sub/", "kfdir", "x" * 250 + ".json"])
def test_plan_refuses_targets_that_are_no_file_names(here, capsys, target):
    (here / "kfdir").mkdir()
    (here / "sub").mkdir()
    before = _listing(here)
    _refused(capsys, ["plan", "kf.json", "--out", target])
    assert _listing(here) == before


def test_a_fifo_and_a_device_given_as_output_are_left_untouched(here, capsys):
    os.mkfifo(here / "pipe")
    _refused(capsys, ["plan", "kf.json", "--out", "pipe"])
    assert stat.S_ISFIFO(os.lstat(here / "pipe").st_mode)
    if os.geteuid() != 0:
        pytest.skip("making a device node needs root")
    os.mknod(here / "null", stat.S_IFCHR | 0o666, os.makedev(1, 3))
    _refused(capsys, ["plan", "kf.json", "--out", "null"])
    _refused(capsys, ["simulate", "kf.json", "--out", "null"])
    assert stat.S_ISCHR(os.lstat(here / "null").st_mode)


def test_plan_writes_both_outputs_or_neither(here, capsys):
    (here / "csvdir").mkdir()
    for csv in ("kf.json/plan.csv", "csvdir"):  # a folder that cannot be made; a folder in the way
        _refused(capsys, ["plan", "kf.json", "--out", "plan.json", "--crazyflie-csv", csv])
        assert _listing(here) == ["csvdir", "kf.json"]  # no plan.json, no temporary
    _refused(capsys, ["plan", "kf.json", "--out", "same.json", "--crazyflie-csv", "./same.json"])
    assert main(["plan", "kf.json", "--out", "plan.json", "--crazyflie-csv", "plan.csv"]) == 0
    assert _listing(here) == ["csvdir", "kf.json", "plan.csv", "plan.json"]
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(os.stat(here / "plan.json").st_mode) == 0o666 & ~mask  # not mkstemp's 0600


def test_simulate_writes_log_and_summary_or_neither(here, capsys):
    assert main(["plan", "kf.json", "--out", "plan.json"]) == 0
    _refused(capsys, ["simulate", "plan.json", "--out", "kf.json/log.csv", "--summary", "s.json"])
    _refused(capsys, ["simulate", "plan.json", "--out", "log.csv", "--summary", "kf.json/x/s.json"])
    assert _listing(here) == ["kf.json", "plan.json"]
    assert main(["simulate", "plan.json", "--out", "log.csv", "--summary", "s.json"]) == 0
    assert _listing(here) == ["kf.json", "log.csv", "plan.json", "s.json"]


def test_commands_make_the_folders_they_write_into(here, capsys):
    assert main(["plan", "kf.json", "--out", "plans/a/plan.json", "--crazyflie-csv", "csv/plan.csv"]) == 0
    assert (here / "plans" / "a" / "plan.json").is_file() and (here / "csv" / "plan.csv").is_file()
    assert main(["simulate", "plans/a/plan.json", "--out", "logs/log.csv", "--summary", "logs/s/summary.json"]) == 0
    assert (here / "logs" / "log.csv").is_file() and (here / "logs" / "s" / "summary.json").is_file()
    before = _listing(here)
    _refused(capsys, ["plan", "missing.json", "--out", "new/plan.json"])  # a failed command makes no folder
    assert _listing(here) == before


def test_a_command_does_not_overwrite_its_input(here, capsys):
    text = (here / "kf.json").read_text()
    _refused(capsys, ["plan", "kf.json", "--out", "kf.json"])
    _refused(capsys, ["plan", "kf.json", "--out", "./kf.json"])
    assert (here / "kf.json").read_text() == text
    assert main(["plan", "kf.json", "--out", "plan.json"]) == 0
    plan = (here / "plan.json").read_text()
    _refused(capsys, ["simulate", "plan.json", "--out", "plan.json"])
    assert (here / "plan.json").read_text() == plan


def test_an_unwritable_place_is_one_error_line(here, capsys):
    _refused(capsys, ["plan", "kf.json", "--out", "/proc/plan.json"])  # procfs takes no new files


def test_files_get_the_umask_of_the_moment_without_it_being_changed(tmp_path):
    from dragaware.io import _umask, write_files

    old = os.umask(0o027)
    try:
        assert _umask() == 0o027 and _umask() == 0o027  # read, and left as it was
        write_files([(tmp_path / "a.txt", "a"), (tmp_path / "b.bin", b"b")])
        assert [stat.S_IMODE(os.stat(tmp_path / n).st_mode) for n in ("a.txt", "b.bin")] == [0o640, 0o640]
    finally:
        os.umask(old)
