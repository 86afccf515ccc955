"""Property-based fuzzing of the command line: whatever the keyframe file, the options and the output
target, `dragaware plan` (then `simulate` on what it wrote) exits 0, or 2 with exactly one `error:`
line on stderr and no traceback, and leaves no file but its declared outputs.

The default profile (``make test``: 600 examples, derandomized) runs well under a minute; ``DRAGAWARE_FUZZ=explore`` runs the
long profile (``DRAGAWARE_FUZZ_EXAMPLES`` examples, default 20,000)."""

import json
import math
import os
import stat
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from dragaware.cli import main

settings.register_profile("default-run", max_examples=600, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture])
settings.register_profile("explore", max_examples=int(os.environ.get("DRAGAWARE_FUZZ_EXAMPLES", "20000")),
                          deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture])
PROFILE = "explore" if os.environ.get("DRAGAWARE_FUZZ") == "explore" else "default-run"

numbers = st.one_of(
    st.floats(-5, 5), st.integers(-5, 5),
    st.sampled_from([0.0, 1e-300, -1e-300, 1e200, -1e200, 1e308, 5e-324, 1e4, 1e4 + 1, 0.01, 0.00999]),
    st.floats(allow_nan=True, allow_infinity=True),
)
junk = st.one_of(st.text(max_size=3), st.booleans(), st.none(), st.just([]), st.just({}), st.just([[1, 2, 3]]))
entry = st.one_of(numbers, numbers, numbers, junk)
point = st.one_of(st.lists(entry, min_size=3, max_size=3), st.lists(entry, max_size=5), junk)
points = st.one_of(st.lists(point, min_size=2, max_size=6), st.lists(point, max_size=1), junk,
                   st.integers(101, 120).map(lambda n: [[float(i), 0.0, 1.0] for i in range(n)]))
documents = st.fixed_dictionaries(
    {"points": points},
    optional={"yaw": st.one_of(st.lists(entry, max_size=6), junk), "v_avg": st.one_of(numbers, junk),
              "extra": st.just(1)},
)
step = st.tuples(st.floats(0.5, 2.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
flyable = st.one_of(st.lists(step, min_size=3, max_size=3), st.lists(step, min_size=1, max_size=4)).map(
    lambda steps: [[0.0, 0.0, 1.0]] + [[sum(s[k] for s in steps[:i + 1]) + (1.0 if k == 2 else 0.0) for k in range(3)]
                                       for i in range(len(steps))])
valid_documents = st.fixed_dictionaries(
    {"points": flyable},
    optional={"v_avg": st.floats(0.5, 3), "yaw": st.just([0.0, 0.3, -0.2, 0.1, 0.0])},
).map(lambda d: {**d, "yaw": d["yaw"][:len(d["points"])]} if "yaw" in d else d)
raw_texts = st.one_of(st.just(""), st.just("{"), st.just("[1, 2]"), st.just('{"points": ' + "[" * 5000 + "]" * 5000 + "}"),
                      st.binary(max_size=20).map(lambda b: b.decode("latin-1")))
targets = st.one_of(st.just("plan.json"), st.just("plan.json"), st.just("plan.json"),
                    st.sampled_from(["", ".", "sub/", "adir", "nodir/p.json", "fifo", "kf.json", "x" * 240]))
any_options = st.fixed_dictionaries({}, optional={
    "--planner": st.sampled_from(["minsnap", "pgd", "ipopt", "exact", "nope"]),
    "--v-avg": st.one_of(st.floats(0.3, 4).map(str), st.sampled_from(["0", "-1", "1e300", "nan", "abc"])),
    "--weight": st.one_of(st.sampled_from(["10", "1000", "3e4"]), st.sampled_from(["-1", "1e308", "inf", "x"])),
    "--crazyflie-csv": st.one_of(st.just("plan.csv"), st.sampled_from(["adir", "nodir/p.csv", "plan.json"])),
})
good_options = st.fixed_dictionaries({"--planner": st.sampled_from(["pgd", "pgd", "ipopt", "exact"])}, optional={
    "--v-avg": st.floats(0.5, 3).map(str), "--weight": st.sampled_from(["10", "1000", "3e4"]),
    "--crazyflie-csv": st.just("plan.csv"),
})
options = st.one_of(good_options, any_options)


def _json_text(doc) -> str:
    def default(o):  # pragma: no cover - the strategies only make JSON values
        raise TypeError
    return json.dumps(doc, default=default, allow_nan=True)


def _tree(folder: Path) -> set:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _check(rc: int, err: str, argv) -> None:
    assert "Traceback" not in err, (argv, err)
    assert rc in (0, 2), (argv, rc, err)
    if rc == 2:
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), (argv, err)
    else:
        assert err.strip() == "", (argv, err)


@pytest.mark.filterwarnings("error::RuntimeWarning")  # the command line prints no numeric warnings either
@settings(settings.get_profile(PROFILE))
@given(doc=st.one_of(valid_documents, valid_documents, documents, documents, raw_texts), target=targets, opts=options)
def test_plan_then_simulate_exit_cleanly(capfd, doc, target, opts):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "adir").mkdir()
        (root / "sub").mkdir()
        os.mkfifo(root / "fifo")
        (root / "kf.json").write_text(doc if isinstance(doc, str) else _json_text(doc))
        before = _tree(root)
        out = "" if target == "" else str(root / target) + ("/" if target.endswith("/") else "")
        argv = ["plan", str(root / "kf.json"), "--out", out]
        for k, v in opts.items():
            argv += [k, str(root / v) if k == "--crazyflie-csv" else v]
        capfd.readouterr()
        rc = main(argv)
        err = capfd.readouterr().err
        event(f"plan exit {rc}, planner {opts.get('--planner', 'minsnap')}")
        _check(rc, err, argv)
        written = [t for t in (target, opts.get("--crazyflie-csv")) if t]  # with the folders write_files makes for them
        outputs = {str(Path(*Path(t).parts[:k + 1])) for t in written for k in range(len(Path(t).parts))} if rc == 0 else set()
        assert _tree(root) - before <= outputs, (argv, _tree(root) - before)
        if rc != 0 or target != "plan.json":
            assert _tree(root) == before or rc == 0, argv
            assert stat.S_ISFIFO(os.lstat(root / "fifo").st_mode)
            return
        rc = main(["simulate", str(root / "plan.json"), "--out", str(root / "log.csv"), "--summary", str(root / "s.json"),
                   "--motor-noise", "0"])
        err = capfd.readouterr().err
        _check(rc, err, "simulate")
        assert math.isfinite(json.loads((root / "s.json").read_text())["position_error"])
