"""Monte Carlo data: reproducible bytes, resumable after kill -9, finite labels, RotorPy agreement."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import dragaware as da
from dragaware import dynamics, spline
from dragaware.cli import main
from dragaware.learned.collect import CollectConfig, collect, compute_shard
from dragaware.learned.sampling import SamplerConfig, sample_keyframes
from dragaware.vehicle import CRAZYFLIE_PAPER
from dragaware.rotorpy_oracle import fly_rotorpy
from dragaware.sim.closed_loop import ClosedLoop
from test_closed_loop import _hopf_yaw, _labels_from

DRAGAWARE = os.path.join(os.path.dirname(sys.executable), "dragaware")


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(Path(folder).iterdir()) if p.suffix in (".npy", ".json") and p.name != "stats.json"}


def test_sampler_follows_the_paper_distribution():
    cfg = SamplerConfig()
    pts = np.stack([sample_keyframes(cfg, 0, i)[0] for i in range(2000)])
    gaps = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    assert gaps.min() >= 1.0 and gaps.max() <= 3.0 and np.abs(pts).max() <= 10.0
    assert np.abs(pts[:, 0].mean(axis=0)).max() < 0.5  # first keyframe uniform in the box
    yaw = np.stack([sample_keyframes(cfg, 0, i)[1] for i in range(500)])
    assert np.abs(yaw).max() <= np.pi / 2 and yaw.std() > 0.8
    assert not np.stack([sample_keyframes(SamplerConfig.test_set(), 0, i)[1] for i in range(20)]).any()
    a, b = sample_keyframes(cfg, 3, 17), sample_keyframes(cfg, 3, 17)
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.array_equal(a[0], sample_keyframes(cfg, 4, 17)[0])


def test_the_paper_code_s_sampler_keeps_every_pair_of_keyframes_apart():
    code = SamplerConfig.paper_code()
    pts = np.stack([sample_keyframes(code, 0, i)[0] for i in range(1000)])
    pair = np.linalg.norm(pts[:, :, None] - pts[:, None, :], axis=3)[:, ~np.eye(4, dtype=bool)]
    assert pair.min() >= 1.0 and pair.max() <= 4.0 and np.abs(pts).max() <= 3.0
    assert not np.stack([sample_keyframes(code, 0, i)[1] for i in range(20)]).any()
    # the text's rule spaces consecutive keyframes only: in the same box some others come closer
    text = np.stack([sample_keyframes(SamplerConfig(box_m=3.0, spacing_m=(1.0, 4.0)), 0, i)[0] for i in range(1000)])
    text_pair = np.linalg.norm(text[:, :, None] - text[:, None, :], axis=3)[:, ~np.eye(4, dtype=bool)]
    assert text_pair.min() < 1.0
    with pytest.raises(ValueError, match="every"):
        SamplerConfig(steps="nearest")


def test_same_bytes_for_any_workers_and_shard_size(tmp_path):
    cfg = CollectConfig(n=300, seed=5, shard_size=100)
    one = collect(cfg, tmp_path / "w1", workers=1, progress=False)
    collect(cfg, tmp_path / "w2", workers=2, progress=False)
    assert _files(tmp_path / "w1") == _files(tmp_path / "w2")
    other = collect(dataclasses.replace(cfg, shard_size=70), tmp_path / "s70", workers=1, progress=False)
    for field in ("vectors", "durations", "keyframes", "labels", "position_error", "saturated_fraction", "crashed", "index"):
        np.testing.assert_array_equal(getattr(one, field), getattr(other, field))
    assert len(one) == 300 and one.vectors.shape == (300, 96) and one.cost(0.5).shape == (300,)
    m = json.loads((tmp_path / "w1" / "manifest.json").read_text())
    assert m["complete"] and m["configuration"]["motor_noise"] == 100.0 and len(m["shards"]) == 3
    assert (tmp_path / "w1" / "labels_hist.png").exists() and json.loads((tmp_path / "w1" / "stats.json").read_text())["flights"] == 300


def test_rerun_verifies_and_repairs_and_refuses_other_configs(tmp_path, capsys):
    folder = tmp_path / "d"
    args = ["collect", "--n", "250", "--seed", "1", "--shard-size", "100", "--out", str(folder), "--quiet"]
    assert main(args) == 0
    reference = _files(folder)
    (folder / "shard_00001.npy").write_bytes(b"corrupt")
    (folder / "shard_00002.npy").unlink()
    (folder / ".manifest.json.x1y2z3.tmp").write_text('{"half": ')  # a kill while the manifest was rewritten
    assert main(args) == 0
    assert _files(folder) == reference and not list(folder.glob(".*tmp"))
    capsys.readouterr()
    assert main(["collect", "--n", "250", "--seed", "2", "--shard-size", "100", "--out", str(folder), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "seed" in err and err.count("\n") == 1
    assert _files(folder) == reference
    assert main(["collect", "--n", "0", "--out", str(tmp_path / "e"), "--quiet"]) == 2
    assert main(["collect", "--n", "5", "--rho-bar", "0,x", "--out", str(tmp_path / "e"), "--quiet"]) == 2


def test_kill_minus_nine_then_rerun_equals_uninterrupted(tmp_path):
    args = ["collect", "--n", "3000", "--seed", "9", "--shard-size", "250", "--workers", "2", "--quiet"]
    subprocess.run([DRAGAWARE, *args, "--out", str(tmp_path / "full")], check=True, capture_output=True)
    proc = subprocess.Popen([DRAGAWARE, *args, "--out", str(tmp_path / "cut")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    manifest = tmp_path / "cut" / "manifest.json"
    deadline = time.time() + 120
    while time.time() < deadline:
        try:
            if json.loads(manifest.read_text())["counts"]["shards_done"] >= 2:
                break
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            pass
        time.sleep(0.02)
    children = _children(proc.pid)
    assert children, "the run should have started worker processes"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = json.loads(manifest.read_text())
    assert not partial["complete"], "the run finished before it could be killed; make it longer"
    subprocess.run([DRAGAWARE, *args, "--out", str(tmp_path / "cut")], check=True, capture_output=True)
    assert _files(tmp_path / "cut") == _files(tmp_path / "full")
    assert not list((tmp_path / "cut").glob(".*tmp*"))
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(p) for p in children):
        time.sleep(0.1)
    assert not [p for p in children if _alive(p)], "workers outlived the killed collector"


def _children(pid):
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid):
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z"


def test_diverging_flights_get_finite_labels():
    strong = dataclasses.replace(CRAZYFLIE_PAPER, rotor_speed_max=1e5, name="crazyflie-unbounded")
    cfg = CollectConfig(n=40, seed=0, shard_size=40, closed_loop=ClosedLoop(strong), motor_noise=0.0,
                        sampler=SamplerConfig(spacing_m=(25.0, 30.0), box_m=20.0, v_avg=60.0))
    records = compute_shard(cfg, 0)
    assert records["crashed"].mean() > 0.5
    for name in ("vector", "labels", "position_error", "saturated_fraction", "durations", "keyframes"):
        assert np.isfinite(records[name]).all(), name


def test_labels_equal_rotorpy(tmp_path):
    cfg = CollectConfig(n=6, seed=2, shard_size=6, motor_noise=0.0)
    data = collect(cfg, tmp_path / "d", progress=False)
    for i in range(len(data)):
        C = spline.vector_to_coefficients(data.vectors[i], 3)
        tk = spline.knot_times(data.durations[i])
        n = ClosedLoop().n_samples(tk[-1])
        x0 = dynamics.hover_state(CRAZYFLIE_PAPER, data.keyframes[i, 0, :3], data.keyframes[i, 0, 3])
        X, controls = fly_rotorpy(CRAZYFLIE_PAPER, C, tk, n, x0=x0)
        ts = np.arange(len(X)) * 0.01
        theirs = _labels_from(X, controls, zip(spline.evaluate(C, tk, ts)[:, :3], spline.evaluate(C, tk, ts, 1)[:, :3]), _hopf_yaw)
        np.testing.assert_allclose(data.labels[i], theirs, rtol=0.01)
        assert bool(data.crashed[i]) == (len(X) < n)


def test_dataset_refuses_bad_folders(tmp_path):
    with pytest.raises(da.InputError, match="no dataset"):
        da.Dataset(tmp_path)
    collect(CollectConfig(n=20, shard_size=10), tmp_path / "d", progress=False)
    (tmp_path / "d" / "shard_00000.npy").write_bytes(b"x")
    with pytest.raises(da.InputError, match="sha256"):
        da.Dataset(tmp_path / "d")
