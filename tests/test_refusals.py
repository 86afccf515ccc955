"""Bad inputs are refused cleanly: exit 2 with one 'error:' line and no file left behind on the
command line, InputError with one sentence in the API, and limits checked before any allocation."""

import json
import os
import threading
import time

import numpy as np
import pytest

import dragaware as da
from conftest import refused
from dragaware.cli import main
from dragaware.learned.collect import CollectConfig, collect
from dragaware.learned.model import TrackingCostModel

KF = [[0.0, 0.0, 1.0], [1.5, 0.5, 1.2], [2.5, -0.5, 1.0], [3.5, 0.5, 1.5]]


def _write(path, obj):
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return str(path)


@pytest.mark.parametrize("keyframes", [
    {"points": [[0, 0, 0], [1e200, 0, 0]]},
    {"points": [[0, 0, 0], [1e308, 0, 0]]},
    {"points": KF, "v_avg": 1e300},
    {"points": KF, "v_avg": 1e-300},
    {"points": [[0, 0, 0], [1, 0, 0]] * 5000},  # 10,000 keyframes
    {"points": [["0", 0, 0], [1, 0, 0]]},
    {"points": [[True, 0, 0], [1, 0, 0]]},
    {"points": [[0, 0, 0], [1, 0]]},
    {"points": [[0, 0, 0], [0.001, 0, 0]]},
    {"points": [[0, 0, 0], [3000, 0, 0]], "v_avg": 0.5},  # a flight of 6,000 s
])
def test_keyframes_out_of_bounds_or_of_the_wrong_type(here, capsys, keyframes):
    refused(capsys, ["plan", _write(here / "kf.json", keyframes), "--out", "plan.json"])
    assert sorted(os.listdir(here)) == ["kf.json"]


def test_keyframes_exactly_the_minimum_spacing_apart_are_accepted():
    plan = da.plan([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.01, 0.01, 0.0]])
    assert len(plan.durations) == 2
    with pytest.raises(da.InputError, match=r"0\.009 m apart; consecutive keyframes must be at least 0\.01 m"):
        da.plan([[0.0, 0.0, 0.0], [0.009, 0.0, 0.0]])
    with pytest.raises(da.InputError, match="real numbers"):
        da.plan([[0, 0, 1j], [1, 0, 0]])


def test_nested_and_non_regular_keyframe_files(here, capsys):
    deep = _write(here / "deep.json", '{"points": ' + "[" * 100_000 + "]" * 100_000 + "}")
    assert "nested too deeply" in refused(capsys, ["plan", deep, "--out", "plan.json"])
    os.mkfifo(here / "fifo")
    assert "not a regular file" in refused(capsys, ["plan", "fifo", "--out", "plan.json"])  # would block
    refused(capsys, ["plan", ".", "--out", "plan.json"])
    refused(capsys, ["plan", _write(here / "kf.json", {"points": KF}), "--out", "p.json", "--v-avg", "1e300"])


def test_plans_that_cannot_be_flown(here, capsys):
    assert main(["plan", _write(here / "kf.json", {"points": KF}), "--out", "plan.json"]) == 0
    plan = json.loads((here / "plan.json").read_text())
    for name, edit in (("big", lambda p: p["segments"][0]["x"].__setitem__(3, 1e308)),
                       ("far", lambda p: p["segments"][1]["x"].__setitem__(0, 1e6)),
                       ("long", lambda p: p["segments"][0].__setitem__("duration", 1e7))):
        tampered = json.loads(json.dumps(plan))
        edit(tampered)
        path = _write(here / f"{name}.json", tampered)
        refused(capsys, ["simulate", path, "--out", "log.csv", "--summary", "s.json"])
    refused(capsys, ["simulate", "plan.json", "--out", "log.csv", "--seed", "-1"])
    assert not (here / "log.csv").exists() and not (here / "s.json").exists()


def test_bad_numbers_and_environment(here, capsys, monkeypatch):
    _write(here / "kf.json", {"points": KF})
    refused(capsys, ["plan", "kf.json", "--planner", "pgd", "--weight", "1e308", "--out", "p.json"])
    refused(capsys, ["collect", "--n", "10", "--seed", "-1", "--out", "d1"])
    refused(capsys, ["collect", "--n", "10", "--rho-bar", "1e308", "--out", "d2"])
    refused(capsys, ["collect", "--n", "10", "--out", ""])
    assert sorted(os.listdir(here)) == ["kf.json"]  # no manifest, no folder
    monkeypatch.setenv("DRAGAWARE_THREADS", "abc")
    assert main(["plan", "kf.json", "--out", "p.json"]) == 0  # min-snap runs no compiled driver
    refused(capsys, ["simulate", "p.json", "--out", "log.csv"])


@pytest.mark.parametrize("call", [
    lambda: da.plan(KF, planner="ipopt", form="bogus"),
    lambda: da.plan(KF, planner="ipopt", hessian="bogus"),
    lambda: da.plan(KF, planner="ipopt", smoothing="x"),
    lambda: da.plan(KF, planner="pgd", model=5),
    lambda: da.plan(KF, planner="pgd", iterations="5"),
    lambda: da.plan(KF, planner="pgd", verify="yes"),
    lambda: da.plan(KF, planner="pgd", weight=1e308),
    lambda: da.plan(KF, v_avg=1e300),
    lambda: da.simulate({}),
    lambda: da.simulate(da.plan(KF), motor_noise="a"),
    lambda: da.simulate(da.plan(KF), seed=-1),
    lambda: da.bundled_model("x"),
])
def test_the_api_raises_input_error_for_every_bad_argument(call):
    with pytest.raises(da.InputError):
        call()


# -- model folders ------------------------------------------------------------------------------

@pytest.fixture
def model_folder(tmp_path):
    src = TrackingCostModel.load(da.bundled_model(0.0))
    return src.save(tmp_path / "m")


def _edit_meta(folder, edit):
    meta = json.loads((folder / "model.json").read_text())
    edit(meta)
    (folder / "model.json").write_text(json.dumps(meta))


@pytest.mark.parametrize("edit", [
    lambda m: m.__setitem__("activation", "tanh"),
    lambda m: m.__setitem__("layer_sizes", [96, 10, 1]),
    lambda m: m.pop("rho_bar"),
    lambda m: m["normalisation"].__setitem__("output_mean", 7.0),
    lambda m: m.__setitem__("weights_file", "../other/weights.npz"),
    lambda m: m.pop("model_sha256"),
])
def test_an_edited_model_json_isrefused(model_folder, edit):
    _edit_meta(model_folder, edit)
    with pytest.raises(da.InputError):
        TrackingCostModel.load(model_folder)


def test_consistently_rehashed_but_broken_models_arerefused(model_folder, tmp_path):
    good = TrackingCostModel.load(model_folder)
    broken = []
    W0, b0 = good.weights[0]
    nan_w = [(np.where(np.arange(W0.size).reshape(W0.shape) == 0, np.nan, W0), b0)] + good.weights[1:]
    broken.append(TrackingCostModel(nan_w, good.input_mean, good.input_std, good.output_mean, good.output_std, "relu", dict(good.meta)))
    broken.append(TrackingCostModel(good.weights, good.input_mean, np.zeros_like(good.input_std), good.output_mean,
                                    good.output_std, "relu", dict(good.meta)))
    broken.append(TrackingCostModel(good.weights, good.input_mean, good.input_std, 1e6, good.output_std, "relu", dict(good.meta)))
    for k, model in enumerate(broken):
        folder = model.save(tmp_path / f"b{k}")  # save writes matching digests: only the schema can catch it
        with pytest.raises(da.InputError, match="malformed"):
            TrackingCostModel.load(folder)


def test_truncated_weights_with_matching_digests_and_deep_json_arerefused(model_folder):
    import hashlib

    from dragaware.learned.model import model_digest

    data = (model_folder / "weights.npz").read_bytes()[:5000]
    (model_folder / "weights.npz").write_bytes(data)
    meta = json.loads((model_folder / "model.json").read_text())
    meta["weights_sha256"] = hashlib.sha256(data).hexdigest()
    meta["model_sha256"] = model_digest(meta, data)  # a careful tamperer
    (model_folder / "model.json").write_text(json.dumps(meta))
    with pytest.raises(da.InputError, match="malformed"):
        TrackingCostModel.load(model_folder)
    (model_folder / "model.json").write_text('{"a": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(da.InputError, match="nested too deeply"):
        TrackingCostModel.load(model_folder)


def test_predictions_that_overflow_are_refused_but_the_planners_see_inf():
    model = TrackingCostModel.load(da.bundled_model(0.0))
    far = np.full((1, model.n_inputs), 1e8)
    assert np.isfinite(model.predict_log(far)).all() and model.predict_log(far)[0] > 710  # beyond float64's exp
    with pytest.raises(da.InputError, match="overflows"):
        model.predict(far)
    assert np.isinf(model.value(far)).all()


def test_unreadable_model_folders_are_one_error(model_folder, tmp_path, capsys):
    (tmp_path / "kf.json").write_text(json.dumps({"points": KF}))
    loop = tmp_path / "loop"
    os.symlink(loop, loop)
    (tmp_path / "latin").mkdir()
    (tmp_path / "latin" / "model.json").write_bytes(b'{"format": "\xff\xfe"}')
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "model.json").write_text((model_folder / "model.json").read_text())
    (empty / "weights.npz").write_bytes(b"")
    for folder in (loop, tmp_path / "latin", empty):
        refused(capsys, ["plan", str(tmp_path / "kf.json"), "--planner", "pgd", "--model", str(folder),
                          "--out", str(tmp_path / "p.json")])
    assert not (tmp_path / "p.json").exists()


# -- one collect per folder ---------------------------------------------------------------------

def test_a_second_collect_into_a_folder_is_refused_at_once(tmp_path):
    folder = tmp_path / "d"
    config = CollectConfig(n=4000, seed=2, shard_size=100)  # a few seconds: the second call comes well within
    errors = []

    def first():
        try:
            collect(config, folder, progress=False)
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    t = threading.Thread(target=first)
    t.start()
    deadline = time.time() + 30
    lock = folder / ".collect.lock"
    # the first collect names itself in the lock just after taking it: wait for the name, not only the file
    while not (lock.exists() and lock.read_text().startswith("process")) and time.time() < deadline:
        time.sleep(0.01)
    t0 = time.perf_counter()
    with pytest.raises(da.InputError, match="being collected into by process"):
        collect(config, folder, progress=False)
    assert time.perf_counter() - t0 < 1.0
    t.join()
    assert not errors
    assert len(collect(config, folder, progress=False)) == 4000  # once it has finished, a rerun verifies and returns


# -- datasets, training and workers --------------------------------------------------------------

def test_tampered_datasets_arerefused(small_dataset, tmp_path):
    import hashlib
    import shutil

    from dragaware.learned.dataset import Dataset

    bad = tmp_path / "bad"
    shutil.copytree(small_dataset, bad)
    shard = bad / "shard_00000.npy"
    records = np.load(shard)
    np.save(shard, records[["index", "vector"]].copy())  # another layout ...
    manifest = json.loads((bad / "manifest.json").read_text())
    manifest["shards"][0]["sha256"] = hashlib.sha256(shard.read_bytes()).hexdigest()  # ... with a consistent hash
    (bad / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(da.InputError, match="another layout"):
        Dataset(bad)
    (bad / "manifest.json").write_bytes(b'{"configuration": "\xff"}')
    with pytest.raises(da.InputError, match="not UTF-8"):
        Dataset(bad)


def test_training_refusals_leave_nothing(small_dataset, here, capsys):
    (here / "file").write_text("x")
    for argv in (["--out", "file"], ["--out", ""], ["--out", "m", "--hidden", "100000000"], ["--out", "m", "--epochs", "0"]):
        refused(capsys, ["train", str(small_dataset), "--rho-bar", "0", *argv, "--quiet"])
    assert sorted(os.listdir(here)) == ["file"]
    import subprocess

    gone = subprocess.Popen(["true"])
    gone.wait()  # a process id that is no longer running
    os.mkdir(here / f".m.dragaware-partial-{gone.pid}-0a1b2c")  # what a train killed with -9 leaves
    running = here / f".m.dragaware-partial-{os.getpid()}-3d4e5f"  # another train's, still running
    user = here / ".m.backup"  # the user's own folder, with a name like a temporary's
    for folder in (running, user):
        folder.mkdir()
        (folder / "keep").write_text("mine")
    assert main(["train", str(small_dataset), "--rho-bar", "0", "--epochs", "1", "--out", "m", "--quiet"]) == 0
    assert sorted(os.listdir(here)) == sorted(["file", "m", running.name, user.name])
    assert (user / "keep").read_text() == "mine" and (running / "keep").read_text() == "mine"


def test_worker_counts_are_bounded(here, capsys):
    for n in ("0", "1000"):
        refused(capsys, ["collect", "--n", "10", "--workers", n, "--out", "d"])
        refused(capsys, ["reproduce", "--quick", "--workers", n, "--out", "r"])
    assert os.listdir(here) == []


def test_a_bundled_model_that_does_not_exist_says_how_to_get_one():
    with pytest.raises(da.InputError, match="bundled ones are for 0, 0.1, 0.5 and 1.*dragaware train"):
        da.bundled_model(0.3)


def test_a_plan_prints_as_one_short_line():
    text = repr(da.plan([[0.0, 0, 1], [1.0, 0, 1], [2.0, 1, 1]]))
    assert "\n" not in text and len(text) < 120 and text.startswith("Plan(planner='minsnap', 3 keyframes, 2 segments")
