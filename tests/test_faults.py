"""The third battery of bad input: file-system faults, interruptions, concurrency, corrupted data and
caches, semantic edges and API types. Nothing of the user's is removed or truncated; every fault is
one clean refusal (exit 2 and one ``error:`` line, or an InputError); valid input is accepted."""

import fcntl
import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import dragaware as da
from conftest import refused
from dragaware import io
from dragaware.cli import main
from dragaware.learned.collect import CollectConfig, collect
from dragaware.learned.dataset import Dataset
from dragaware.learned.model import TrackingCostModel
from dragaware.sim.closed_loop import UNFLOWN_SAMPLE_COST

KF = [[0.0, 0.0, 1.0], [1.5, 0.5, 1.2], [2.5, -0.5, 1.0], [3.5, 0.5, 1.5]]
DRAGAWARE = [sys.executable, "-m", "dragaware.cli"]


def _keyframes(path, points=KF):
    path.write_text(json.dumps({"points": points}))
    return str(path)


def _copy(folder, to):
    import shutil

    shutil.copytree(folder, to)
    return to


# -- data loss -----------------------------------------------------------------------------------

def test_the_three_data_loss_traps_leave_the_planted_files_untouched(small_dataset, here, capsys):
    # 1. a user folder named like train's temporaries beside --out
    backup = here / "D" / ".models.backup"
    backup.mkdir(parents=True)
    (backup / "notes.txt").write_text("the user's")
    assert main(["train", str(small_dataset), "--rho-bar", "0", "--epochs", "1", "--out", "D/models", "--quiet"]) == 0
    assert (backup / "notes.txt").read_text() == "the user's"
    assert sorted(os.listdir(here / "D")) == [".models.backup", "models"]
    # 2. a collect lock that is a symbolic link to a user file (and one that is a hard link to it)
    precious = here / "precious.txt"
    precious.write_text("do not truncate me")
    for link in (os.symlink, os.link):
        folder = here / f"ds_{link.__name__}"
        folder.mkdir()
        link(precious, folder / ".collect.lock")
        with pytest.raises(da.InputError, match="collect lock"):
            collect(CollectConfig(n=10, seed=1, shard_size=10), folder, progress=False)
        assert precious.read_text() == "do not truncate me"
    # 3. ocp asked to write over its own keyframes: refused before any solve
    kf = _keyframes(here / "kf.json")
    before = (here / "kf.json").read_bytes()
    t0 = time.perf_counter()
    assert "also an input" in refused(capsys, ["ocp", kf, "--out", kf])
    assert time.perf_counter() - t0 < 5.0 and (here / "kf.json").read_bytes() == before


def test_a_folder_another_process_wrote_meanwhile_is_not_replaced(here):
    with pytest.raises(da.InputError, match="another process meanwhile"):
        with io.writing_folder(here / "m") as tmp:
            (tmp / "a").write_text("mine")
            (here / "m").mkdir()
            (here / "m" / "theirs").write_text("theirs")
    assert os.listdir(here / "m") == ["theirs"]
    assert sorted(os.listdir(here)) == ["m"]  # the temporary is gone


def test_model_folders_follow_the_umask(small_dataset, here):
    old = os.umask(0o022)
    try:
        assert main(["train", str(small_dataset), "--rho-bar", "0", "--epochs", "1", "--out", "m", "--quiet"]) == 0
    finally:
        os.umask(old)
    assert (here / "m").stat().st_mode & 0o777 == 0o755
    assert (here / "m" / "model.json").stat().st_mode & 0o777 == 0o644


def test_two_writers_of_the_same_outputs_rename_whole_sets(here):
    """write_files renames under the folder's lock: while another holder has it, nothing is renamed."""
    fd = os.open(here, os.O_RDONLY | os.O_DIRECTORY)
    fcntl.flock(fd, fcntl.LOCK_EX)
    done = threading.Event()
    writer = threading.Thread(target=lambda: (io.write_files([(here / "a.json", "1"), (here / "a.csv", "1")]), done.set()))
    writer.start()
    time.sleep(0.3)
    assert not done.is_set() and not (here / "a.json").exists()
    os.close(fd)  # releases the lock
    writer.join(5)
    assert done.is_set() and (here / "a.json").read_text() == (here / "a.csv").read_text() == "1"


# -- silent wrong results ------------------------------------------------------------------------

@pytest.mark.parametrize("gains", [
    {"kp_att": float("nan")}, {"kd_att": float("inf")}, {"kp_pos": (6.5, float("nan"), 15.0)},
    {"kd_pos": (4.0, 4.0, -9.0)}, {"kp_att": 0.0}, {"kp_att": 10**400}, {"kp_pos": "abc"}, {"kp_pos": (1, 2)},
    {"kd_att": True}, {"kp_att": 1j},
])
def test_gains_must_be_finite_positive_real_numbers(gains):
    with pytest.raises(da.InputError):
        da.SE3Gains(**gains)


def test_positional_string_gains_and_other_bad_loop_parts_are_input_errors():
    for make in (lambda: da.SE3Gains("abc"), lambda: da.SE3(gains="stiff"), lambda: da.ClosedLoop(vehicle="foo"),
                 lambda: da.ClosedLoop(vehicle=[1]), lambda: da.ClosedLoop(controller="pid"),
                 lambda: da.ClosedLoop(controller=3), lambda: da.ClosedLoop(substeps=0), lambda: da.ClosedLoop(dt="x")):
        with pytest.raises(da.InputError):
            make()


class _Scaled:
    """A controller whose rotor command is the SE(3) law's times ``factor`` (NaN: non-finite at once)."""

    name = "scaled"

    def __init__(self, factor=float("nan"), drop=None, size=None):
        self.factor, self.drop, self.size = factor, drop, size

    def parameters(self):
        return {"factor": str(self.factor), "drop": self.drop, "size": self.size}

    def command(self, vehicle, x, ref):
        out = da.SE3().command(vehicle, x, ref)
        out["eta_cmd"] = out["eta_cmd"] * ca.SX(self.factor)
        if self.drop:
            del out[self.drop]
        if self.size:
            out["moment"] = out["moment"][: self.size]
        return out


@pytest.mark.parametrize("backend", ["compiled", "casadi"])
def test_a_flight_non_finite_at_its_first_sample_is_a_crash_with_the_documented_labels(backend):
    plan = da.plan(KF)
    run = da.simulate(plan, controller=_Scaled(), motor_noise=0, backend=backend)
    samples = int(da.ClosedLoop().n_samples(plan.duration))
    assert run.crashed
    assert run.position_error == UNFLOWN_SAMPLE_COST * samples
    assert run.cost(0) == UNFLOWN_SAMPLE_COST * samples
    exact = da.plan(KF, planner="exact", controller=_Scaled())  # plans on that cost, not on a cost of 0
    assert exact.status["tracking_cost_true"] == UNFLOWN_SAMPLE_COST * samples


def test_malformed_controller_output_is_an_input_error():
    plan = da.plan(KF)
    for bad in (_Scaled(1.0, drop="moment"), _Scaled(1.0, size=2)):
        with pytest.raises(da.InputError, match="controller 'scaled'"):
            da.simulate(plan, controller=bad)


def test_masked_complex_and_object_arrays_arerefused():
    model = TrackingCostModel.load(da.bundled_model(0.0))
    c = da.plan(KF).vector()[None]
    for bad in (np.ma.masked_array(c, mask=np.zeros_like(c, bool)), c.astype(complex), c.astype(object), c.astype(bool),
                c.astype(str), [list(c[0, :-1]) + [10**400]], "c"):
        with pytest.raises(da.InputError):
            model.predict(bad)
    assert model.predict(c.astype(np.float32)).shape == (1,)
    masked = np.ma.masked_array(KF, mask=np.zeros((4, 3), bool))
    for bad in (masked, np.array(KF, dtype=complex), np.array(KF, dtype=object), [[0, 0, 0], [1, 0, 10**400]]):
        with pytest.raises(da.InputError):
            da.plan(bad)
    with pytest.raises(da.InputError, match="masked"):
        da.plan(KF, yaw=np.ma.masked_array(np.zeros(4), mask=[0, 1, 0, 0]))
    with pytest.raises(da.InputError, match="too large"):
        da.plan(KF, v_avg=10**400)


def _edit_manifest(folder, edit):
    path = folder / "manifest.json"
    m = json.loads(path.read_text())
    edit(m)
    path.write_text(json.dumps(m))


@pytest.mark.parametrize("edit", [
    lambda m: m["configuration"].__setitem__("n", 30),           # its n
    lambda m: m["shards"].pop(),                                  # its shard list
    lambda m: m["shards"].append(dict(m["shards"][0])),           # a shard twice
    lambda m: m["shards"][0].__setitem__("file", "../elsewhere.npy"),
    lambda m: m["shards"][0].__setitem__("n", 0),                 # an empty shard
    lambda m: m["shards"].__setitem__(0, "shard_00000.npy"),      # a malformed entry
    lambda m: m.__setitem__("shards", []),                        # no shards at all
    lambda m: m["counts"].__setitem__("shards", 0),
])
def test_hand_edited_manifests_arerefused(small_dataset, tmp_path, edit):
    folder = _copy(small_dataset, tmp_path / "d")
    _edit_manifest(folder, edit)
    with pytest.raises(da.InputError, match="malformed"):
        Dataset(folder)


def test_an_empty_shard_with_a_matching_manifest_and_non_finite_labels_arerefused(small_dataset, tmp_path, capsys):
    folder = _copy(small_dataset, tmp_path / "d")
    shard = folder / "shard_00001.npy"
    records = np.load(shard)
    np.save(shard, records[:0])
    _edit_manifest(folder, lambda m: m["shards"][1].__setitem__("sha256", hashlib.sha256(shard.read_bytes()).hexdigest()))
    with pytest.raises(da.InputError, match="another layout or number"):
        Dataset(folder)
    for label in (float("nan"), -1.0):
        bad = records.copy()
        bad["labels"][3, 0] = label
        np.save(shard, bad)
        _edit_manifest(folder, lambda m: m["shards"][1].__setitem__("sha256", hashlib.sha256(shard.read_bytes()).hexdigest()))
        line = refused(capsys, ["train", str(folder), "--rho-bar", "0", "--out", str(tmp_path / "m"), "--quiet"])
        assert "learning rate" not in line and str(folder) in line


def test_a_shard_that_is_a_folder_or_a_link_to_a_device(small_dataset, tmp_path):
    folder = _copy(small_dataset, tmp_path / "d")
    (folder / "shard_00000.npy").unlink()
    (folder / "shard_00000.npy").mkdir()
    with pytest.raises(da.InputError, match="is a folder"):
        Dataset(folder)
    os.rmdir(folder / "shard_00000.npy")
    os.symlink("/dev/zero", folder / "shard_00000.npy")
    with pytest.raises(da.InputError, match="not a regular file"):
        Dataset(folder)


# -- valid input accepted ------------------------------------------------------------------------

def _spaced(n):
    angles = np.linspace(0.0, 1.5 * np.pi, n)
    return np.column_stack([2.0 * np.cos(angles) + 0.3 * np.arange(n), 2.0 * np.sin(angles), 1.0 + 0.1 * np.sin(3 * angles)])


@pytest.mark.parametrize("n", [5, 8, 12])
def test_the_exact_planner_plans_any_number_of_keyframes(n):
    plan = da.plan(_spaced(n), planner="exact")
    minsnap = da.plan(_spaced(n))
    assert len(plan.durations) == n - 1 and plan.status["success"]
    assert plan.status["objective"] <= plan.status["minsnap_objective"]
    np.testing.assert_allclose(plan.evaluate(plan.t_keyframes)[:, :3], _spaced(n), atol=1e-8)
    assert not np.array_equal(plan.coefficients, minsnap.coefficients)


def test_ocp_solves_five_keyframes_from_its_default_guess(here, capsys):
    kf = _keyframes(here / "kf.json", KF + [[4.5, 1.5, 1.2]])
    assert main(["ocp", kf, "--quiet", "--out", "ocp.json"]) == 0
    out = json.loads((here / "ocp.json").read_text())
    assert out["status"]["success"] and len(out["t"]) > 100


def test_keyframes_whose_spline_cannot_be_flown_are_refused_by_plan_naming_the_gaps(here, capsys):
    kf = _keyframes(here / "kf.json", [[0, 0, 1], [0.01, 0, 1], [100, 0, 1]])
    line = refused(capsys, ["plan", kf, "--out", "p.json"])
    assert "0.01 m then 100 m" in line and not (here / "p.json").exists()


# -- crashes and hangs ---------------------------------------------------------------------------

def test_a_corrupt_compiled_library_is_rebuilt_and_a_cache_that_cannot_be_used_falls_back(tmp_path, monkeypatch):
    from dragaware.sim import backends

    source = "double dragaware_fault_probe(double x) { return 2.0 * x; }\n"
    monkeypatch.setenv("DRAGAWARE_CACHE", str(tmp_path / "cache"))
    lib = backends.compiled_path(source, "probe")
    whole = lib.read_bytes()
    for damage in (lambda: os.truncate(lib, len(whole) // 2), lambda: os.truncate(lib, 0), lambda: lib.unlink()):
        damage()
        assert backends.compiled_path(source, "probe") == lib and lib.read_bytes() == whole
    fn = backends.compile_library(source, "probe").dragaware_fault_probe
    fn.restype, fn.argtypes = __import__("ctypes").c_double, [__import__("ctypes").c_double]
    assert fn(1.5) == 3.0
    (tmp_path / "afile").write_text("x")
    monkeypatch.setenv("DRAGAWARE_CACHE", str(tmp_path / "afile"))
    backends._PRIVATE_CACHE.clear()
    with pytest.warns(RuntimeWarning, match="cannot be used"):
        private = backends.compiled_path(source, "probe")
    assert private.parent != tmp_path / "afile" and private.read_bytes() == whole


def test_a_compile_says_so_where_a_person_watches_and_nowhere_else(tmp_path, monkeypatch, capsys):
    from dragaware.sim import backends

    monkeypatch.setattr(backends, "_ANNOUNCED", [])
    monkeypatch.setenv("DRAGAWARE_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("DRAGAWARE_PROGRESS", raising=False)
    backends.compiled_path("double dragaware_quiet_probe(double x) { return x; }\n", "quiet_probe")
    assert capsys.readouterr().err == ""  # captured: no terminal, so no line
    monkeypatch.setattr(backends, "_ANNOUNCED", [])
    monkeypatch.setenv("DRAGAWARE_PROGRESS", "1")
    backends.compiled_path("double dragaware_said_probe(double x) { return x; }\n", "said_probe")
    backends.compiled_path("double dragaware_said_again(double x) { return x; }\n", "said_again")  # a short one, after the first
    big = "static const double big[] = {" + ",".join(["1.0"] * 60_000) + "};\ndouble dragaware_big(int i) { return big[i]; }\n"
    backends.compiled_path(big, "big_probe")
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("dragaware: compiling said_probe for this machine, once") and len(err) == 3
    assert err[1].startswith("dragaware: compiling big_probe") and "few minutes" in err[1]
    assert err[2].startswith("dragaware: compiled big_probe in ")


def test_compiler_failures_are_one_line():
    from dragaware.sim.backends import _first_error

    noise = "In file included from x.c:1:\n x.c: In function 'f':\nx.c:3:1: error: expected ';'\n   3 | }\n" * 10
    assert _first_error(noise) == "x.c:3:1: error: expected ';'"


@pytest.mark.parametrize("target", ["manifest.json", "weights.npz", "model.json"])
def test_fifos_and_devices_in_place_of_data_files_are_refused_without_blocking(small_dataset, tmp_path, target):
    import shutil

    folder = _copy(small_dataset if target == "manifest.json" else Path(da.bundled_model(0.0)), tmp_path / "f")
    load = Dataset if target == "manifest.json" else TrackingCostModel.load
    (folder / target).unlink()
    os.mkfifo(folder / target)
    t0 = time.perf_counter()
    with pytest.raises(da.InputError, match="not a regular file"):
        load(folder)
    assert time.perf_counter() - t0 < 2.0
    (folder / target).unlink()
    os.symlink("/dev/zero", folder / target)
    with pytest.raises(da.InputError, match="not a regular file"):
        load(folder)
    (folder / target).unlink()
    with open(folder / target, "wb") as f:  # sparse, past its limit: refused by its size before it is read
        f.truncate((2**30 if target == "weights.npz" else 100 * 2**20) + 1)
    with pytest.raises(da.InputError, match="larger than"):
        load(folder)
    shutil.rmtree(folder)


# -- interruptions -------------------------------------------------------------------------------

def test_an_interrupt_inside_a_solver_is_raised_when_it_returns():
    from dragaware.interrupts import deferred_interrupt

    reached = []
    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupt() as flag:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            reached.append(bool(flag))  # the solver would have run on to here
    assert reached == [True]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_ctrl_c_during_an_ocp_solve_exits_130_and_writes_nothing(here):
    kf = _keyframes(here / "kf.json")
    proc = subprocess.Popen([*DRAGAWARE, "ocp", kf, "--out", "ocp.json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=here)
    for line in proc.stdout:  # IPOPT's iteration log: the solve is under way
        if line.lstrip().startswith("10 "):
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.strip().splitlines() == ["error: interrupted"], err
    assert sorted(os.listdir(here)) == ["kf.json"]


# -- command-line tracebacks and unclean refusals ------------------------------------------------

def test_train_output_folders_that_cannot_be_used(small_dataset, here, capsys):
    os.mkdir(here / "real")
    os.symlink(here / "real", here / "link")
    for out in ("x" * 250, "link", "file/m"):
        if out == "file/m":
            (here / "file").write_text("x")
        refused(capsys, ["train", str(small_dataset), "--rho-bar", "0", "--out", out, "--quiet"])
    refused(capsys, ["train", str(small_dataset), "--rho-bar", "0", "--seed", "-1", "--out", "m", "--quiet"])
    assert sorted(os.listdir(here)) == ["file", "link", "real"] and os.listdir(here / "real") == []


def test_collect_lock_that_is_a_folder_and_reproduce_over_a_malformed_summary(here, capsys):
    os.makedirs(here / "d" / ".collect.lock")
    assert "collect lock" in refused(capsys, ["collect", "--n", "10", "--out", "d", "--quiet"])
    for text in ("[1, 2]", '{"size": "tiny", "models": "bundled", "experiments": [1]}', "{", "\xff"):
        (here / "r").mkdir(exist_ok=True)
        (here / "r" / "summary.json").write_text(text, encoding="latin-1")
        assert "summary" in refused(capsys, ["reproduce", "--size", "tiny", "--only", "fig1a", "--out", "r"])


def test_threads_setting_with_a_non_ascii_digit(monkeypatch, capsys, here):
    monkeypatch.setenv("DRAGAWARE_THREADS", "\u00b2")
    plan = _keyframes(here / "kf.json")
    assert main(["plan", plan, "--out", "p.json"]) == 0
    assert "DRAGAWARE_THREADS" in refused(capsys, ["simulate", "p.json", "--out", "log.csv"])


def _run(argv, **kw):
    return subprocess.run([*DRAGAWARE, *argv], capture_output=True, text=True, **kw)


def test_stdout_or_stderr_that_cannot_be_written(here):
    kf = _keyframes(here / "kf.json")
    with open("/dev/full", "w") as full:
        proc = subprocess.run([*DRAGAWARE, "plan", kf, "--out", "p.json"], stdout=full, stderr=subprocess.PIPE, text=True)
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [
        "error: cannot write to standard output (No space left on device); the output files are written"]
    with open("/dev/full", "w") as full:
        proc = subprocess.run([*DRAGAWARE, "plan", "missing.json", "--out", "p.json"], stderr=full)
    assert proc.returncode == 2
    reader = subprocess.Popen([*DRAGAWARE, "plan", kf, "--out", "q.json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    reader.stdout.close()  # a closed pipe
    assert reader.wait(60) == 2 and b"Broken pipe" in reader.stderr.read()
    assert (here / "p.json").exists() and (here / "q.json").exists()


def test_a_file_size_limit_gives_warning_lines_not_compiler_output(here, tmp_path):
    import resource

    kf = _keyframes(here / "kf.json")
    env = dict(os.environ, DRAGAWARE_CACHE=str(tmp_path / "fresh"))

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (40_000, 40_000))

    proc = subprocess.run([*DRAGAWARE, "plan", kf, "--planner", "exact", "--out", "p.json"], capture_output=True, text=True,
                          env=env, preexec_fn=limit, timeout=300)
    lines = proc.stderr.strip().splitlines()  # a warning per compiled part that falls back, nothing else
    assert proc.returncode == 0 and 1 <= len(lines) <= 2 and all(line.startswith("warning: ") for line in lines), proc.stderr


# -- API types -----------------------------------------------------------------------------------

def test_python_ints_beyond_float64_and_endless_iterations_are_input_errors():
    plan, big = da.plan(KF), 10**400
    run = da.simulate(plan, motor_noise=0)
    for call in (lambda: da.plan(KF, planner="pgd", weight=big), lambda: da.plan(KF, v_max=big),
                 lambda: da.plan(KF, v_max=3.0, yaw_rate_max=big), lambda: da.plan(KF, planner="pgd", iterations=big),
                 lambda: da.plan(KF, planner="exact", iterations=10**6), lambda: da.simulate(plan, motor_noise=big),
                 lambda: run.cost(big), lambda: da.bundled_model(big), lambda: plan.evaluate([big]),
                 lambda: plan.evaluate([0.1], order=big), lambda: plan.evaluate([[0.1]])):
        with pytest.raises(da.InputError):
            call()


def test_plan_files_with_wrong_waypoints_or_booleans_arerefused(here):
    da.plan(KF).save("p.json")
    good = json.loads((here / "p.json").read_text())
    for edit in (lambda p: p["waypoints"][2].__setitem__(1, 3.0), lambda p: p["yaw"].__setitem__(1, 0.5),
                 lambda p: p["segments"][0].__setitem__("duration", True), lambda p: p["waypoints"][0].__setitem__(0, False),
                 lambda p: p.__setitem__("status", [1]), lambda p: p.__setitem__("segments", [1, 2])):
        bad = json.loads(json.dumps(good))
        edit(bad)
        (here / "bad.json").write_text(json.dumps(bad))
        with pytest.raises(da.InputError):
            da.Plan.load("bad.json")
    assert da.Plan.load("p.json").waypoints.shape == (4, 3)


def test_file_names_as_bytes_paths_or_other_types(here):
    plan = da.plan(KF)
    plan.save(b"p.json")
    assert da.Plan.load(b"p.json").waypoints.shape == (4, 3)
    with pytest.raises(da.InputError, match="file name"):
        plan.save(3)
    with pytest.raises(da.InputError, match="file name"):
        da.Plan.load(None)
