"""Every reproduction experiment runs at a tiny size; every experiments/ script has an entry point."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dragaware.cli import main
from dragaware.experiments.paper_setup import TINY, fly, evaluation_sets
from dragaware.experiments.reproduce import EXPERIMENTS, reproduce
from dragaware.planners import planning_problem

ROOT = Path(__file__).resolve().parents[1]


def test_reproduce_tiny_writes_every_figure_and_table(tmp_path, capsys):
    summary = reproduce(tmp_path, size=TINY, progress=False)
    assert set(summary["experiments"]) == set(EXPERIMENTS) == {"fig1a", "fig1b", "fig2a", "fig2b", "tables",
                                                               "controller_vs_planner", "model_mismatch"}
    with open(tmp_path / "model_mismatch" / "rows.csv") as fh:
        mismatch = list(csv.DictReader(fh))
    from dragaware.experiments.model_mismatch import CONDITIONS, DEFAULT_PLANS, METHODS

    flown = [m for m in METHODS if m[1] in DEFAULT_PLANS and m[3] is not None]  # the baselines have no row
    assert len(mismatch) == len(CONDITIONS) * len(flown)  # one distribution
    default = [r for r in mismatch if r["method"] == METHODS[1][0]]
    assert all(float(r["worst_ratio"]) <= 1.0 for r in default if "wind" not in r["condition"])  # verified on the corners
    assert (tmp_path / "model_mismatch" / "mismatch.png").stat().st_size > 0
    with open(tmp_path / "controller_vs_planner" / "rows.csv") as fh:
        head_to_head = list(csv.DictReader(fh))
    assert len(head_to_head) == 2 * 2 * 9  # vehicles x distributions x methods
    assert {float(r["median_ratio"]) for r in head_to_head if r["method"] == "min-snap + SE(3)"} == {1.0}
    assert all(r["step_median_ms"] for r in head_to_head if "NMPC" in r["method"])
    assert (tmp_path / "controller_vs_planner" / "ratios.png").stat().st_size > 0
    for stem in ("fig1a", "fig1b", "fig2a", "fig2b"):
        for ext in ("png", "pdf", "json"):
            assert (tmp_path / f"{stem}.{ext}").stat().st_size > 0
    with open(tmp_path / "tables.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["method"] for r in rows] == ["minsnap", "minsnap+drag", "pgd", "ipopt", "exact"]
    assert rows[0]["sets"] == "3" and rows[-1]["sets"] == "1"
    pts, yaw, d = evaluation_sets(TINY.test_sets)
    c0 = planning_problem(pts, yaw, d).c0
    base, drag = fly(c0, d), fly(c0, d, "se3-drag")
    assert float(rows[0]["position_error_median_m2"]) == pytest.approx(float(np.median(base.position_error)), rel=1e-12)
    assert float(rows[1]["median_ratio_to_minsnap"]) == pytest.approx(
        float(np.median(drag.position_error / base.position_error)), rel=1e-12)
    assert "| minsnap |" in (tmp_path / "tables.md").read_text()
    fig2a = json.loads((tmp_path / "fig2a.json").read_text())
    f = fig2a["flights"]
    assert fig2a["reduction_vs"]["minsnap"] == pytest.approx(1 - f["ours"]["position_error_m2"] / f["minsnap"]["position_error_m2"])
    # the showcase: the typical (median) saturating set under min-snap, whatever ours does there
    pts, yaw, d = evaluation_sets(TINY.test_sets)
    sat = fly(planning_problem(pts, yaw, d).c0, d).saturated_fraction
    saturating = sorted((f, i) for i, f in enumerate(sat) if f > 0)
    assert saturating, "the tiny sets should include a saturating one"
    assert fig2a["test_set"] == saturating[(len(saturating) - 1) // 2][1]
    assert fig2a["saturating_sets"]["sets"] == len(saturating)
    assert fig2a["saturating_sets"]["largest_saturation_set"]["test_set"] == int(np.argmax(sat))
    # the showcase flies the same plan of ours as the sets behind fig2a's spread (the paper's PGD, unverified)
    from dragaware.experiments.paper_setup import OURS, learned_plans, models_or_bundled

    C, _, _ = learned_plans(TINY.test_sets, OURS["planner"], str(models_or_bundled()[OURS["rho_bar"]]), OURS["weight"])
    i = fig2a["test_set"]
    assert f["ours"]["position_error_m2"] == pytest.approx(float(fly(C[[i]], d[[i]], index=[i]).position_error[0]), rel=1e-9)
    out = capsys.readouterr().out
    assert "tiny run, smaller than the paper's" in out and "[fig2a]" in out
    assert json.loads((tmp_path / "summary.json").read_text())["size"] == "tiny"


def test_reproduce_the_paper_s_code_profile(tmp_path, capsys):
    """--profile code: the paper code's test sets, bounded min-snap as the baseline, the bundled
    paper-code models, accelerated PGD at w = 1, and figure 2b by the code's metric beside ours."""
    from dragaware.experiments.paper_setup import CODE, SEED, RHO_BARS, learned_plans, models_or_bundled
    from dragaware.learned.sampling import SamplerConfig
    from dragaware.planners.accelerated_pgd import solve_accelerated_pgd
    from dragaware.api import load_model

    assert main(["reproduce", "--size", "tiny", "--profile", "code", "--out", str(tmp_path)]) == 0
    assert "(code profile)" in capsys.readouterr().out
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["profile"] == "code" and summary["ocp_sets"] == 0
    with open(tmp_path / "tables.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["method"] for r in rows] == ["minsnap", "minsnap+drag", "accelerated-pgd", "exact"]
    pts, yaw, d = evaluation_sets(TINY.test_sets, sampler=SamplerConfig.paper_code())
    problem = planning_problem(pts, yaw, d, bounds=(3.0, 2 * np.pi))
    base = fly(problem.c0, d, profile=CODE)
    assert float(rows[0]["position_error_median_m2"]) == pytest.approx(float(np.median(base.position_error)), rel=1e-12)
    model = load_model(str(models_or_bundled(None, CODE)[0.0]))
    C, _ = solve_accelerated_pgd(problem, model, 1.0)
    np.testing.assert_array_equal(C, learned_plans(TINY.test_sets, "accelerated-pgd", str(models_or_bundled(None, CODE)[0.0]),
                                                   1.0, CODE)[0])
    ours = fly(C, d, profile=CODE)
    assert float(rows[2]["median_ratio_to_minsnap"]) == pytest.approx(float(np.median(ours.position_error / base.position_error)),
                                                                      rel=1e-12)
    fig2b = json.loads((tmp_path / "fig2b.json").read_text())
    assert fig2b["profile"] == "code" and fig2b["weight"] == 1.0
    code = fig2b["per_rho_bar"]["0"]["paper_code_metric"]
    own = fly(C, d, profile=CODE, seed=SEED + 1).position_error / base.position_error  # noise of its own
    assert code["kept"] + code["removed"] == TINY.test_sets and code["median_ratio_all"] == pytest.approx(float(np.median(own)))
    assert len(fig2b["per_rho_bar"]) == len(RHO_BARS)
    # one folder, one profile
    assert main(["reproduce", "--size", "tiny", "--only", "fig2a", "--out", str(tmp_path)]) == 2
    assert "(code profile)" in capsys.readouterr().err


def test_reproduce_only_reruns_named_experiments_into_the_summary(tmp_path, capsys):
    reproduce(tmp_path, size=TINY, progress=False, only=["fig2a"])
    first = json.loads((tmp_path / "summary.json").read_text())
    reproduce(tmp_path, size=TINY, progress=False, only=["fig1b"])
    assert list(json.loads((tmp_path / "summary.json").read_text())["experiments"]) == ["fig2a", "fig1b"]
    assert first["experiments"]["fig2a"]["headline"].startswith("position error reduction")
    assert main(["reproduce", "--quick", "--only", "fig9", "--out", str(tmp_path)]) == 2
    assert main(["reproduce", "--quick", "--only", "fig2a", "--out", str(tmp_path)]) == 2  # a tiny folder
    assert "from a tiny run" in capsys.readouterr().err
    assert main(["reproduce", "--size", "tiny", "--only", "fig2a", "--out", str(tmp_path)]) == 0  # the same size
    assert main(["reproduce", "--quick", "--size", "tiny", "--only", "fig2a", "--out", str(tmp_path / "x")]) == 2
    assert "--quick and --size tiny contradict" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_tables_hand_the_ocp_comparison_resume_and_the_run_s_model(tmp_path, monkeypatch):
    from dataclasses import replace

    from dragaware import bundled_model
    from dragaware.experiments import ocp_comparison, tables
    from dragaware.experiments.paper_setup import RHO_BARS

    calls = []
    monkeypatch.setattr(ocp_comparison, "run", lambda **kw: calls.append(kw) or ([], "", ""))
    size = replace(TINY, ocp_sets=2)
    tables.run(out=tmp_path / "a", size=size, progress=False)
    retrained = {r: bundled_model(r) for r in RHO_BARS}  # stands in for --retrain's folders
    tables.run(out=tmp_path / "b", size=size, models=retrained, progress=False, resume=True)
    tables.run(out=tmp_path / "c", size=size, progress=False, workers=2)
    assert [(c["n"], c["resume"], c["model"], c["workers"]) for c in calls] == [
        (2, False, None, 1), (2, True, retrained[0.0], 1), (2, False, None, 2)]


def test_reproduce_with_an_unreachable_scheduler_writes_nothing(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "r"
    assert main(["reproduce", "--quick", "--scheduler", "tcp://127.0.0.1:1", "--out", str(out)]) == 2
    assert capsys.readouterr().err.startswith("error: cannot reach the Dask scheduler")
    assert not out.exists()


def test_reproduce_cli_reports_a_bad_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["reproduce", "--quick", "--out", str(blocker / "sub")]) == 2
    assert capsys.readouterr().err.startswith("error: cannot create output folder")


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "experiments").glob("*.py")))
def test_experiment_script_has_an_entry_point(script):
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / script), "--help"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "usage:" in proc.stdout
