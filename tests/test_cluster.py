"""Collecting through a Dask cluster (a scheduler and two single-threaded workers, separate processes)
gives the bytes of a local run, also when a worker is killed mid-run."""

import filecmp
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from dragaware.cli import main  # noqa: E402
from dragaware.learned.collect import CollectConfig, collect  # noqa: E402


@pytest.fixture()
def cluster(tmp_path):
    """(address, worker processes) of a scheduler on 127.0.0.1 and two workers with one thread each."""
    from dragaware.cluster import local_processes

    with local_processes(tmp_path, workers=2, threads=1) as running:
        yield running


def _same_folder(a: Path, b: Path) -> None:
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    match, mismatch, errors = filecmp.cmpfiles(a, b, names, shallow=False)
    assert not mismatch and not errors, (mismatch, errors)


def test_cluster_collect_equals_local_even_when_a_worker_dies(cluster, tmp_path):
    address, workers = cluster
    config = CollectConfig(n=6000, seed=11, shard_size=100)
    local = tmp_path / "local"
    collect(config, local, progress=False)

    remote = tmp_path / "remote"
    result = {}
    run = threading.Thread(target=lambda: result.setdefault("data", collect(config, remote, progress=False,
                                                                                 scheduler=address)))
    run.start()
    while len(list(remote.glob("shard_*.npy"))) < 2 and run.is_alive():
        time.sleep(0.02)
    shards_at_kill = len(list(remote.glob("shard_*.npy")))
    workers[0].kill()  # mid-run: its tasks are rescheduled on the other worker
    run.join(timeout=600)
    assert not run.is_alive() and "data" in result
    assert 2 <= shards_at_kill < config.n_shards, shards_at_kill
    _same_folder(local, remote)


def test_cli_collect_through_cluster_and_unreachable_scheduler(cluster, tmp_path, capsys):
    address, _ = cluster
    assert main(["collect", "--n", "300", "--shard-size", "100", "--seed", "3", "--quiet", "--scheduler", address,
                 "--out", str(tmp_path / "remote")]) == 0
    assert main(["collect", "--n", "300", "--shard-size", "100", "--seed", "3", "--quiet",
                 "--out", str(tmp_path / "local")]) == 0
    _same_folder(tmp_path / "local", tmp_path / "remote")
    assert main(["collect", "--n", "10", "--quiet", "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.startswith("error: cannot reach the Dask scheduler")
    assert not (tmp_path / "x").exists()


def test_ocp_comparison_through_cluster_equals_local_but_for_times(cluster, tmp_path, ocp_comparison_two_sets):
    from conftest import OCP_COMPARISON_KW, but_times, copy_finished_sets
    from dragaware.experiments import ocp_comparison

    address, _ = cluster
    local = ocp_comparison_two_sets[0]  # the same comparison solved in this process
    remote, _, _ = ocp_comparison.run(n=2, out=tmp_path / "remote", scheduler=address, **OCP_COMPARISON_KW)

    assert but_times(remote) == but_times(local) and len(local) == 2 * 10
    # a client restarted after one set: the cluster solves only the other, as a local resume would
    partial = tmp_path / "partial"
    copy_finished_sets(ocp_comparison_two_sets[3], partial, [0])
    resumed, _, _ = ocp_comparison.run(n=2, out=partial, scheduler=address, resume=True, **OCP_COMPARISON_KW)
    assert resumed[:10] == local[:10] and but_times(resumed) == but_times(local)  # set 0 kept, times included


def test_learned_vs_exact_through_cluster_equals_local_but_for_times(cluster, tmp_path):
    from dragaware.experiments import learned_vs_exact

    address, _ = cluster
    local, _ = learned_vs_exact.run(n=2, seed=9, out=tmp_path / "local", noise_seeds=1, progress=False)
    remote, _ = learned_vs_exact.run(n=2, seed=9, out=tmp_path / "remote", noise_seeds=1, progress=False,
                                     scheduler=address)

    def strip(rows):
        return [{k: v for k, v in r.items() if "time" not in k} for r in rows]

    assert strip(remote) == strip(local)


def test_planner_evaluation_through_cluster_equals_local_but_for_times(cluster, tmp_path):
    from dragaware import bundled_model
    from dragaware.experiments.planner_evaluation import planner_evaluation

    address, _ = cluster
    kw = {"n": 4, "weights": (1000.0,), "models": {0.0: bundled_model(0.0)}, "rotorpy_sample": 0, "progress": False}
    local = planner_evaluation(out=tmp_path / "local", **kw)
    remote = planner_evaluation(out=tmp_path / "remote", scheduler=address, **kw)

    def strip(rows):
        return [{k: v for k, v in r.items() if "time" not in k} for r in rows]

    assert [r["method"] for r in local["rows"]][2:] == ["pgd rho_bar=0 w=1000", "ipopt rho_bar=0 w=1000"]
    assert strip(remote["rows"]) == strip(local["rows"])
