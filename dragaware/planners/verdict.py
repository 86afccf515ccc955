"""How a plan is judged: the objective J = c'Hc + w g(c), and the rule that no planner hands out a
result worse than min-snap.

:func:`objective` evaluates J with any penalty. With the exact closed loop's penalty
(:class:`~dragaware.planners.exact.ExactPenalty`, the simulator flying each plan noiselessly) it is
the **true objective**, :func:`true_objective`: the one measure that verification, the exact
planner's judge and every evaluation use.

:func:`verified_choice`: fly candidate plans and min-snap and keep, per set, the candidate with the
lowest true objective among those that beat min-snap's and drift no further from their reference,
provided that under the vehicle's motor noise (paired streams from ``NOISE_SEED``, the same for
both) it also drifts no further on average (else min-snap): the rule behind verify-before-commit.
Where an uncertainty set is given (:mod:`dragaware.uncertainty`), the candidate kept on the model
must also track no worse than min-snap on every vehicle of the set's corners, or a plan between it
and min-snap that does (:func:`ensemble_choice`), before the noise check. The noise check is sequential: it starts from ``NOISE_STREAMS`` streams (``NOISE_STREAMS_AT_LIMITS``
where the candidate's noiseless flight saturates a rotor) and doubles them while the mean paired
difference lies within ``NOISE_Z`` standard errors of 0, up to ``NOISE_STREAMS_MAX``, where the sign
of the mean decides.

:func:`finalize`: a solve that fails, returns non-finite numbers, leaves A c = b or does not lower
the objective below min-snap's returns min-snap with ``fallback`` true and a message.
"""

from __future__ import annotations

import functools

import numpy as np

from .problem import PlanningProblem
from .status import PlanStatus

# the noise check of verification: paired streams of the vehicle preset's motor noise, from a seed of
# their own (no evaluation draws from it). A plan that saturates a rotor when flown noiselessly is
# where noise can make the loop lose its reference (a rare stream, a large error), so it is flown on
# more streams (the plans that flew worse than min-snap under noise while passing 8 streams were all
# saturating ones: benchmarks/README.md). Where min-snap itself loses its reference on some streams,
# the paired errors are heavy-tailed and 64 streams can still point the wrong way, so an
# inconclusive mean (within NOISE_Z standard errors of 0) is measured again on twice the streams.
NOISE_STREAMS, NOISE_STREAMS_AT_LIMITS, NOISE_STREAMS_MAX, NOISE_Z, NOISE_SEED = 8, 64, 1024, 2.0, 917_503
# where the nominal choice tracks worse than min-snap on a vehicle of the uncertainty set, plans
# between it and min-snap (c0 + alpha (c - c0), feasible for every alpha) are tried, nearest it first
BLENDS = (1.0, 0.8, 0.6, 0.4, 0.2)
# IPOPT stops after which the reduced (unconstrained) form's iterate is still a feasible plan, usable
# when it lowers the objective (finalize checks that)
USABLE_STOPS = ("Maximum_Iterations_Exceeded", "Search_Direction_Becomes_Too_Small", "Solved_To_Acceptable_Level")


def objective(problem: PlanningProblem, penalty, weight: float, C: np.ndarray):
    """(J, snap, g) (each (B,)) for decision vectors C (B, n_c) of the B sets."""
    snap = problem.snap(C)
    gv = penalty.value(C, problem.durations)
    return snap + weight * gv, snap, gv


def true_objective(problem: PlanningProblem, C: np.ndarray, loop, rho_bar: float, weight: float):
    """(J, snap, flights): J = c'Hc + w cost_rho_bar of the noiseless flight of each row of C in the
    closed loop ``loop`` (the simulator, crash rule included); ``flights`` the FlightBatch."""
    flights = fly_noiseless(C, problem.durations, loop, rho_bar)
    snap = problem.snap(C)
    return snap + weight * flights.labels[:, 0], snap, flights


def fly_noiseless(C: np.ndarray, durations: np.ndarray, loop, rho_bar: float):
    """The simulator's noiseless flights (summaries only, cost(rho_bar) labelled) of decision vectors
    C (B, n_c) on segment durations (B, m) (or (1, m) shared by all rows), s."""
    from .. import spline
    from ..sim.rollout import SUMMARY_ONLY, rollout

    C = np.asarray(C, float)
    d = np.asarray(durations, float)
    d = d if len(d) == len(C) else np.repeat(d, len(C), axis=0)
    return rollout(spline.vector_to_coefficients(C, d.shape[1]), d, loop, None, (float(rho_bar),), SUMMARY_ONLY)


def verified_choice(problem: PlanningProblem, candidates: np.ndarray, loop, rho_bar: float, weight: float,
                    noise_streams: int = NOISE_STREAMS, noise_streams_at_limits: int = NOISE_STREAMS_AT_LIMITS,
                    noise_streams_max: int = NOISE_STREAMS_MAX, ensemble=()) -> dict:
    """Judge candidates (K, B, n_c), K per set, against min-snap by flights (module doc).

    Per set, the kept candidate has the lowest true objective among those with a true objective
    below min-snap's and a position error no larger than min-snap's (the evaluation metric: a plan
    with less velocity or yaw error can still drift further from its reference); it is then flown
    with streams of the loop's vehicle's motor noise, as min-snap is with the same streams, and kept
    only if its mean position error is no larger (0 streams or a noiseless vehicle: no such check):
    ``noise_streams`` streams first (``noise_streams_at_limits`` where its noiseless flight saturates
    a rotor), doubled while the mean paired difference is within ``NOISE_Z`` standard errors of 0,
    up to ``noise_streams_max``. Where no candidate passes, min-snap is kept. ``ensemble``: closed
    loops of vehicles that differ from the loop's (an uncertainty set's corners); the nominal choice
    must also track no worse than min-snap on each (:func:`ensemble_choice`), before the noise check. Returns a dict of arrays:
    ``C`` (B, n_c) the kept plans, ``kept`` (B,) the candidate's index or -1 for min-snap, ``best``
    (B,) the best candidate before the noise check (or -1), ``noise_rejected`` (B,) where the noise
    check turned the best candidate down, ``noisy_position_error`` (2, B) the best candidate's and
    min-snap's mean under noise (NaN without the check), ``noise_streams`` (B,) how many streams
    judged each set (0: none), and
    (K + 1, B) each, the candidates' then min-snap's (last row) ``true_objective``, ``true_cost``
    (cost(rho_bar)) and ``position_error`` (m^2, summed over the 100 Hz samples).
    """
    K, B, _ = candidates.shape
    rows = np.concatenate([candidates.reshape(K * B, -1), problem.c0])
    sets = np.concatenate([np.tile(np.arange(B), K), np.arange(B)])
    flights = fly_noiseless(rows, problem.durations[sets], loop, rho_bar)  # true_objective, row by row
    snap = np.concatenate([problem.snap(c) for c in candidates] + [problem.snap(problem.c0)])
    true = snap + weight * flights.labels[:, 0]
    J, cost, err = (a.reshape(K + 1, B) for a in (true, flights.labels[:, 0], flights.position_error))
    better = (J[:K] < J[K]) & (err[:K] <= err[K])
    kept = best = np.where(better.any(axis=0), np.where(better, J[:K], np.inf).argmin(axis=0), -1)
    C = np.where((kept >= 0)[:, None], candidates[np.maximum(kept, 0), np.arange(B)], problem.c0)
    robust = None
    if ensemble:
        C, kept, robust = ensemble_choice(problem, C, kept, J, err, loop, ensemble, rho_bar, weight)
    noisy = np.full((2, B), np.nan)
    rejected = np.zeros(B, bool)
    streams = np.zeros(B, int)
    std = float(loop.vehicle.motor_noise_std)
    judged = np.flatnonzero(kept >= 0)
    if noise_streams > 0 and std > 0 and judged.size:
        # whether the candidate saturates a rotor on the model (a blend kept in its place is judged as it)
        saturates = flights.saturated_fraction.reshape(K + 1, B)[np.maximum(kept, 0), np.arange(B)] > 0
        first = np.where(saturates[judged], max(noise_streams, noise_streams_at_limits), noise_streams)
        check = _sequential_noise_check(problem.take(judged, light=True), C[judged], loop, std, first, max(noise_streams_max, first.max()))
        noisy[:, judged], streams[judged], rejected[judged] = check
        kept = np.where(rejected, -1, kept)
        C = np.where(rejected[:, None], problem.c0, C)
    return {"C": C, "kept": kept, "best": best, "noise_rejected": rejected, "noisy_position_error": noisy,
            "noise_streams": streams, "true_objective": J, "true_cost": cost, "position_error": err, "ensemble": robust}


def ensemble_choice(problem: PlanningProblem, C: np.ndarray, kept: np.ndarray, J: np.ndarray, err: np.ndarray, loop,
                    ensemble, rho_bar: float, weight: float):
    """The nominal choice judged on the vehicles of an uncertainty set (module doc): (C, kept, record).

    ``C`` (B, n_c) the plans chosen on the model, ``kept`` (B,) -1 where that is min-snap, ``J`` and
    ``err`` (., B) whose last rows are min-snap's true objective and position error. ``ensemble``: closed loops, each the loop's controller flying another vehicle or in wind
    (:meth:`dragaware.uncertainty.Perturbation.loop`). Where set i kept candidate ``kept[i]`` on the
    nominal vehicle, the plans ``c0 + alpha (c - c0)`` for ``alpha`` in :data:`BLENDS` (1: the
    candidate itself; nearer min-snap as alpha falls) are tried in that order, and the first is kept
    that, noiselessly, tracks no worse than min-snap on every vehicle of the ensemble and, for alpha
    < 1, also passes the nominal rule (a true objective below min-snap's, a position error no
    larger); where none does, min-snap. The candidate itself is flown first, the blends only where it
    fails. ``record`` (dict of (B,) arrays): ``alpha`` (NaN: min-snap), ``worst_ratio`` the largest
    ratio over the ensemble of the kept plan's position error to min-snap's (NaN: min-snap kept),
    ``rejected`` where the nominal choice was given up, and ``vehicles`` the ensemble's size."""
    B, E = problem.B, len(ensemble)
    alpha = np.where(kept >= 0, 1.0, np.nan)
    worst = np.full(B, np.nan)
    judged = np.flatnonzero(kept >= 0)
    if judged.size == 0:
        return C, kept, {"alpha": alpha, "worst_ratio": worst, "rejected": np.zeros(B, bool), "vehicles": E}
    n = judged.size
    both = _ensemble_errors(problem.take(np.concatenate([judged, judged]), light=True), np.concatenate([C[judged], problem.c0[judged]]),
                            ensemble, rho_bar)  # (E, 2n): the plans', then min-snap's, on every vehicle (one call each)
    base = both[:, n:]
    ratio = (both[:, :n] / base).max(axis=0)
    ok = ratio <= 1.0
    worst[judged[ok]] = ratio[ok]
    failed = judged[~ok]
    if failed.size:
        fsub, fbase = problem.take(failed, light=True), base[:, ~ok]
        n, A = failed.size, len(BLENDS) - 1
        blends = np.stack([fsub.c0 + a * (C[failed] - fsub.c0) for a in BLENDS[1:]])  # (A, n, n_c)
        rows = blends.reshape(A * n, -1)
        many = fsub.take(np.tile(np.arange(n), A), light=True)
        nominal_J, _, flights = true_objective(many, rows, loop, rho_bar, weight)
        nominal_ok = ((nominal_J.reshape(A, n) < J[-1, failed]) & (flights.position_error.reshape(A, n) <= err[-1, failed]))
        r = (_ensemble_errors(many, rows, ensemble, rho_bar).reshape(E, A, n) / fbase[:, None]).max(axis=0)
        passing = nominal_ok & (r <= 1.0)
        first = np.where(passing.any(axis=0), passing.argmax(axis=0), -1)
        for j, i in enumerate(failed):
            if first[j] >= 0:
                C[i], alpha[i], worst[i] = blends[first[j], j], BLENDS[1 + first[j]], r[first[j], j]
            else:
                C[i], alpha[i], kept[i] = problem.c0[i], np.nan, -1
    rejected = np.zeros(B, bool)
    rejected[failed] = True
    return C, kept, {"alpha": alpha, "worst_ratio": worst, "rejected": rejected, "vehicles": E}


def _ensemble_errors(problem: PlanningProblem, C: np.ndarray, ensemble, rho_bar: float) -> np.ndarray:
    """Position errors (E, B), m^2, of plans C (B, n_c) flown noiselessly in each closed loop of the ensemble."""
    return np.stack([fly_noiseless(C, problem.durations, e, rho_bar).position_error for e in ensemble])


def verify_stage(problem: PlanningProblem, C: np.ndarray, statuses: list[dict], candidates: np.ndarray, loop,
                 rho_bar: float, weight: float, iterates: bool, noise_streams: int = NOISE_STREAMS,
                 uncertainty=None) -> tuple[np.ndarray, list[dict]]:
    """Verification as a stage of the pipeline, for every set at once: judge ``candidates`` (K, B,
    n_c) (PGD's iterates, ``iterates`` true; or the planner's results) against min-snap by
    :func:`verified_choice`, and record the verdict in each set's status (``verify``, and
    ``fallback`` / ``message`` where it overrules the solver's own rule). Returns the kept plans
    (B, n_c) and the statuses. ``noise_streams`` 0: the noiseless rule alone (how the bundled models
    chose their default weights). ``uncertainty``: an :class:`~dragaware.uncertainty.UncertaintySet`
    (None: the nominal one) whose corners the kept plan must also pass (``verify["uncertainty"]``)."""
    ensemble = uncertainty_loops(loop, uncertainty)
    v = verified_choice(problem, candidates, loop, rho_bar, weight, noise_streams=noise_streams, ensemble=ensemble)
    K = len(candidates)
    out = []
    for i, status in enumerate(statuses):
        kept, best = int(v["kept"][i]), int(v["best"][i])
        k = best if best >= 0 else K - 1  # the numbers of the best candidate, else of the last
        J, cost, err = (v[name][:, i] for name in ("true_objective", "true_cost", "position_error"))
        status = PlanStatus(status)
        record = {
            "candidates": K,
            "candidate_true_cost": float(cost[k]), "minsnap_true_cost": float(cost[-1]),
            "candidate_true_objective": float(J[k]), "minsnap_true_objective": float(J[-1]),
            "candidate_position_error": float(err[k]), "minsnap_position_error": float(err[-1]),
            "kept": "candidate" if kept >= 0 else "minsnap",
            "vehicle": loop.vehicle.name, "controller": loop.controller.name, "rho_bar": rho_bar,
        }
        if iterates:
            record["iterate"] = k + 1  # PGD's iteration count at the reported candidate
        if np.isfinite(v["noisy_position_error"][0, i]):
            record["noisy_position_error"] = {"candidate": float(v["noisy_position_error"][0, i]),
                                              "minsnap": float(v["noisy_position_error"][1, i]),
                                              "streams": int(v["noise_streams"][i]), "motor_noise": loop.vehicle.motor_noise_std}
            record["noise_rejected"] = bool(v["noise_rejected"][i])
        if uncertainty is not None:
            record["uncertainty"] = uncertainty_record(uncertainty, v["ensemble"], i)
        status["verify"] = record
        robust_rejected = v["ensemble"] is not None and bool(v["ensemble"]["rejected"][i]) and kept < 0
        if kept < 0 and not status["fallback"]:
            status["fallback"] = True
            status["message"] = (f"verification: the plan and every plan between it and min-snap track worse than "
                                 f"min-snap on a vehicle of the uncertainty set {uncertainty.name!r}; returned min-snap"
                                 if robust_rejected else
                                 "verification: min-snap flies with a lower true objective or position error "
                                 "(noiselessly, or on average under motor noise); returned min-snap")
        elif kept >= 0 and status["fallback"]:  # the network judged the plan no better; the simulator did
            status["fallback"], status["success"] = False, True
            status["message"] = "verification: an iterate flies with a lower true objective than min-snap"
        out.append(status)
    return v["C"], out


def robust_exact_stage(problem: PlanningProblem, C: np.ndarray, statuses: list[dict], loop, rho_bar: float, weight: float,
                       uncertainty, penalty=None) -> tuple[np.ndarray, list[dict]]:
    """The exact planner's acceptance judged on an uncertainty set's corners too: each set's result
    that beat min-snap by its penalty (its safety rule) is kept where it tracks no worse than
    min-snap on every corner, else the nearest blend that does and beats min-snap's true objective
    on the model (:func:`ensemble_choice`), else min-snap; the verdict in
    ``status["verify"]["uncertainty"]``. ``penalty``: the planner's (None: the model's flight); a
    blend's status gives its objective by it."""
    kept = np.array([-1 if s["fallback"] else 0 for s in statuses])
    J_ms, _, ms = true_objective(problem, problem.c0, loop, rho_bar, weight)
    J = np.stack([np.full(problem.B, np.nan), J_ms])
    err = np.stack([np.full(problem.B, np.nan), ms.position_error])
    C, kept, robust = ensemble_choice(problem, C.copy(), kept, J, err, loop, uncertainty_loops(loop, uncertainty), rho_bar,
                                      weight)
    out = []
    for i, status in enumerate(statuses):
        status = PlanStatus(status)
        status.setdefault("verify", {})["uncertainty"] = uncertainty_record(uncertainty, robust, i)
        if robust["rejected"][i]:
            snap = float(problem.snap(C[i][None])[0])
            if kept[i] < 0:
                status.update(fallback=True, success=False, objective=status["minsnap_objective"], snap=snap,
                              tracking_cost_true=(status["minsnap_objective"] - snap) / weight if weight else 0.0,
                              message=f"the result and every plan between it and min-snap track worse than min-snap on "
                                      f"a vehicle of the uncertainty set {uncertainty.name!r}; returned min-snap")
            elif penalty is None:  # a blend: its own true objective on the model
                true, _, flights = true_objective(problem.take([i]), C[i][None], loop, rho_bar, weight)
                status.update(objective=float(true[0]), snap=snap, tracking_cost_true=float(flights.labels[0, 0]))
            else:  # a blend: its own objective by the planner's penalty
                value, _, cost = objective(problem.take([i]), penalty, weight, C[i][None])
                status.update(objective=float(value[0]), snap=snap, tracking_cost_true=float(cost[0]))
        out.append(status)
    return C, out


def uncertainty_loops(loop, uncertainty) -> tuple:
    """The closed loops of an uncertainty set's corners flown with ``loop``'s controller (none for None)."""
    return () if uncertainty is None else _uncertainty_loops(loop, uncertainty)


@functools.lru_cache(maxsize=64)
def _uncertainty_loops(loop, uncertainty) -> tuple:
    return tuple(p.loop(loop) for p in uncertainty.ensemble())


def uncertainty_record(uncertainty, robust: dict | None, i: int) -> dict:
    """What the plan status records of set i's judgement on the uncertainty set's corners
    (``robust``: :func:`ensemble_choice`'s record, None where the set has no corners)."""
    out = {"set": uncertainty.name, "vehicles": 0 if robust is None else robust["vehicles"]}
    if robust is not None:
        alpha, worst = float(robust["alpha"][i]), float(robust["worst_ratio"][i])
        out.update(alpha=None if np.isnan(alpha) else alpha, worst_ratio=None if np.isnan(worst) else worst,
                   nominal_choice_rejected=bool(robust["rejected"][i]))
    return out


def _sequential_noise_check(problem: PlanningProblem, C: np.ndarray, loop, std: float, first: np.ndarray, most: int):
    """(means (2, B) of the plans' and min-snap's position error, streams (B,), rejected (B,)): set i
    is flown on streams 0..first[i]-1 of ``NOISE_SEED``, then on as many again while the mean paired
    difference (plan - min-snap) lies within NOISE_Z standard errors of 0 and fewer than ``most``
    streams have been flown; rejected where the final mean difference is positive."""
    B = problem.B
    n = np.zeros(B, int)
    sums, sum_d, sum_d2 = np.zeros((2, B)), np.zeros(B), np.zeros(B)
    todo, count = np.arange(B), np.asarray(first, int).copy()
    while todo.size:
        e, owner = _paired_noisy_errors(problem.take(todo, light=True), C[todo], loop, std, n[todo], count)
        d = e[0] - e[1]
        np.add.at(sums, (slice(None), todo[owner]), e)
        np.add.at(sum_d, todo[owner], d)
        np.add.at(sum_d2, todo[owner], d * d)
        n[todo] += count
        mean = sum_d[todo] / n[todo]
        var = np.maximum(sum_d2[todo] - n[todo] * mean**2, 0.0) / np.maximum(n[todo] - 1, 1)
        undecided = (np.abs(mean) <= NOISE_Z * np.sqrt(var / n[todo])) & (n[todo] < most)
        count = np.minimum(n[todo], most - n[todo])[undecided]
        todo = todo[undecided]
    return sums / n, n, sum_d > 0


def _paired_noisy_errors(problem: PlanningProblem, C: np.ndarray, loop, std: float, start: np.ndarray, count: np.ndarray):
    """(errors (2, S), owner (S,)): the position errors (m^2) of plans C (first row) and of min-snap
    (second) over paired noise streams start[i]..start[i]+count[i]-1 of ``NOISE_SEED`` for set i,
    and the set each of the S = sum(count) pairs belongs to."""
    from .. import spline
    from ..sim.rollout import SUMMARY_ONLY, MotorNoise, rollout

    owner = np.repeat(np.arange(problem.B), count)
    rows = np.concatenate([C[owner], problem.c0[owner]])
    d = np.concatenate([problem.durations[owner]] * 2)
    index = np.concatenate([np.arange(a, a + k) for a, k in zip(start, count)])
    flights = rollout(spline.vector_to_coefficients(rows, problem.m), d, loop,
                      MotorNoise(std, NOISE_SEED, np.tile(index, 2), reuse=True),
                      (0.0,), SUMMARY_ONLY)  # the same streams for a plan and its min-snap
    return flights.position_error.reshape(2, -1), owner


def new_info(B: int) -> dict:
    """The per-set solver report every planner returns beside its result."""
    return {"success": np.zeros(B, bool), "iterations": np.zeros(B, int), "solve_time_s": np.zeros(B),
            "message": np.full(B, "", dtype=object)}


def finalize(problem: PlanningProblem, penalty, weight: float, C: np.ndarray, info: dict,
             cost_key: str = "tracking_cost_predicted"):
    """Apply the safety rules; returns (C, status list of dicts) with min-snap where a solve did not
    help. ``cost_key`` names the penalty's value in the status: ``tracking_cost_predicted`` for a
    learned model, ``tracking_cost_true`` for the simulated flight."""
    J0, snap0, g0 = objective(problem, penalty, weight, problem.c0)
    finite = np.isfinite(C).all(axis=1)
    Cs = np.where(finite[:, None], C, problem.c0)
    J, snap, gv = objective(problem, penalty, weight, Cs)
    residual = np.abs(np.einsum("bij,bj->bi", problem.A, Cs) - problem.b).max(axis=1)
    scale = np.abs(problem.b).max(axis=1) + 1.0
    out_C, statuses = Cs.copy(), []
    for i in range(problem.B):
        reason = ""
        if not finite[i]:
            reason = "the solver returned non-finite numbers"
        elif not info["success"][i]:
            reason = f"the solver failed ({info['message'][i] or 'no convergence'})"
        elif not np.isfinite(J[i]) or J[i] >= J0[i]:
            reason = "the solve did not lower the objective below min-snap's"
        elif residual[i] > 1e-7 * scale[i]:
            reason = "the solution left the constraint set A c = b"
        fallback = bool(reason)
        if fallback:
            out_C[i] = problem.c0[i]
        k = i if not fallback else None
        statuses.append(PlanStatus.of(
            not fallback, fallback, info["iterations"][i], info["solve_time_s"][i],
            (reason + "; returned min-snap") if fallback else str(info["message"][i] or ""),
            objective=float(J0[i] if fallback else J[k]), snap=float(snap0[i] if fallback else snap[k]),
            **{cost_key: float(g0[i] if fallback else gv[k])}, minsnap_objective=float(J0[i])))
    return out_C, statuses
