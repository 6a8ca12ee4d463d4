"""The MPC's fallback when a solve cannot be used (late, failed, outside the limits): the previous
plan's move for the cycle first, the switching controller only when there is no valid plan; every
fallback logged with what decided and why. On the kinematic stand-in (tests/control_problems.py),
solve times injected (no test depends on this machine's speed)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pandas as pd
import pytest

from control_problems import LIMITS, ModelRig
from mammobot_oc.control import ControlModel, MpcController, MpcSettings, Reference, StopRules, run
from mammobot_oc.control.mpc import check_move

TARGET = np.array([[12.0, 50.0]]) * 1e-3
#: a logged command may exceed a limit by the log's rounding only (mm, 6 digits)
LOG_ROUND_MM = 1e-5


@pytest.fixture(scope="module")
def m2() -> ControlModel:
    return ControlModel.fit_dataset("M2")


def _decided(frame: pd.DataFrame) -> pd.DataFrame:
    return frame[frame["mode"].notna() & ~frame["mode"].isin(["end", "stopped"])]


def _within_limits(rows: pd.DataFrame) -> None:
    grow = rows["cmd_mode"] == "grow"
    assert (rows.loc[grow, "cmd_insert_mm"].abs()
            <= 1e3 * LIMITS.insert_per_cycle_m + LOG_ROUND_MM).all()
    assert (rows["cmd_tendon_mm"].abs() <= 1e3 * LIMITS.tendon_per_cycle_m + LOG_ROUND_MM).all()
    lo, hi = (1e3 * v for v in LIMITS.tendon_range_m)
    assert rows["tendon_travel_mm"].between(lo - LOG_ROUND_MM, hi + LOG_ROUND_MM).all()


class _Recorder(MpcController):
    """Keeps each cycle's previous plan as the fallback sees it (to check the move it sends)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.plans: list = []

    def step(self, observation, target, report):
        plan = None if self._plan is None else (self._plan["inputs"].copy(), self._plan["age"])
        decision = super().step(observation, target, report)
        self.plans.append((plan, decision))
        return decision


def test_forced_tiny_deadline_runs_on_the_previous_plan_and_logs_every_fallback(m2, tmp_path):
    """Every solve late: the first cycle has no plan (switching), every later one follows the
    previous cycle's plan (its second move), each logged as a late fallback to the plan."""
    ticks = itertools.count()
    ctrl = _Recorder(m2, MpcSettings(horizon=10, deadline=0.5),
                     timer=lambda: 1.0 * next(ticks))          # every solve "takes" 1 s
    log = tmp_path / "cycles.csv"
    result = run(ModelRig(m2, seed=2), ctrl, Reference.targets(TARGET), log=log,
                 rules=StopRules(max_cycles=120))
    frame = pd.read_csv(log)
    rows = _decided(frame)
    decided = rows[rows["mode"] != "align"]
    assert len(decided) > 20
    assert decided["mode"].str.startswith("fallback-").all()
    assert decided["info_fallback_reason"].str.startswith("late:").all()
    assert ctrl.fallbacks_ == len(decided)
    to = decided["info_fallback_to"]
    assert to.iloc[0] == "switching"
    assert decided["info_plan_rejected"].iloc[0] == "no previous plan"
    assert (to.iloc[1:] == "plan").mean() > 0.9
    assert (decided.loc[to == "plan", "mode"] == "fallback-plan").all()
    assert (decided.loc[to == "plan", "info_plan_age"] >= 1).all()
    assert ctrl.plan_fallbacks_ == (to == "plan").sum()
    _within_limits(rows)
    # the loop keeps running on the plans: it reaches the target
    assert result.n_converged == 1


def test_a_plan_fallback_sends_the_previous_plans_move_for_this_cycle(m2):
    ticks = itertools.count()

    def timer():                # two calls per solve; every third solve "takes" 1 s
        i = next(ticks)
        solve = i // 2
        return float(solve) + (1.0 if i % 2 and solve % 3 == 2 else 0.0)

    ctrl = _Recorder(m2, MpcSettings(horizon=10, deadline=0.5), timer=timer)
    run(ModelRig(m2, seed=3), ctrl, Reference.targets(TARGET), rules=StopRules(max_cycles=60))
    used = [(plan, d) for plan, d in ctrl.plans if d.mode == "fallback-plan"]
    assert len(used) >= 5
    for (inputs, age), decision in used:
        planned = inputs[age + 1]          # the age the fallback sees is one cycle older
        assert decision.info["plan_age"] == age + 1
        sent = np.array([decision.command.insert_m, decision.command.tendon_m])
        for v, p in zip(sent, planned):
            assert v == 0.0 if abs(p) < ctrl.settings.min_move else v == pytest.approx(p)
    # the MPC decided the two cycles in three that were on time
    assert sum(d.mode == "mpc" for _, d in ctrl.plans) > 1.5 * len(used)


def _failing(ctrl: MpcController, fail) -> None:
    """Make the solves ``fail(i)`` of ``ctrl`` fail (solver status), the others as solved."""
    solve = ctrl.problem.solve
    count = itertools.count()

    def failing_solve(*args, **kwargs):
        sol = solve(*args, **kwargs)
        if kwargs.get("robust"):        # the retry of a failed solve fails too
            return dataclasses.replace(sol, success=False, status="forced failure")
        return (dataclasses.replace(sol, success=False, status="forced failure")
                if fail(next(count)) else sol)

    ctrl.problem.solve = failing_solve


def test_failed_solves_follow_the_plan_until_it_is_too_old_then_switching(m2, tmp_path):
    ctrl = MpcController(m2, MpcSettings(horizon=10, plan_max_age=3))
    _failing(ctrl, lambda i: i >= 8)       # the first 8 solves succeed, then none
    log = tmp_path / "cycles.csv"
    run(ModelRig(m2, seed=4), ctrl, Reference.targets(TARGET), log=log,
        rules=StopRules(max_cycles=20))
    rows = _decided(pd.read_csv(log))
    rows = rows[rows["mode"] != "align"]
    failed = rows[rows["info_fallback_reason"].fillna("").str.startswith("solver: forced")]
    assert len(failed) >= 8
    # a failed solve leaves no plan: the last good one is followed for plan_max_age cycles
    head = failed.iloc[:4]
    assert list(head["info_fallback_to"]) == ["plan"] * 3 + ["switching"]
    assert list(head["info_plan_age"].iloc[:3]) == [1, 2, 3]
    assert "cycles old" in head["info_plan_rejected"].iloc[3]
    assert (failed["info_fallback_to"].iloc[4:] == "switching").all()
    assert (failed["info_plan_rejected"].iloc[4:] == "no previous plan").all()
    _within_limits(rows)


def test_a_plan_move_outside_the_limits_is_not_sent(m2):
    """The previous plan's move is re-checked at the measured state: a tendon at its range's
    end refuses the plan's tendon step, and the switching controller decides."""
    ctrl = MpcController(m2, MpcSettings(horizon=10))
    rig = ModelRig(m2, seed=5)
    report = rig.home()
    ctrl.reset(report, rig.limits)
    from mammobot_oc.control import Target
    ctrl._plan = {"inputs": np.tile([0.5e-3, 0.8e-3], (10, 1)), "age": 0}
    hi = rig.limits.tendon_range_m[1]
    x0 = np.array([0.03, hi - 0.1e-3, 0.0])
    move, why = ctrl._plan_move({"inputs": np.tile([0.5e-3, 0.8e-3], (10, 1)), "age": 1}, x0,
                                0.03)
    assert move is None and "tendon to" in why
    assert check_move([0.5e-3, 0.8e-3], x0, rig.limits, 0.03) in why
    ticks = itertools.count()
    ctrl.timer = lambda: 1.0 * next(ticks)                    # late
    rig.d = hi - 0.1e-3
    rig.l = rig.s = 0.03
    decision = ctrl.step(rig.observe(), Target(TARGET[0]), rig.read())
    assert decision.info["fallback_to"] == "switching"
    assert decision.info["plan_rejected"].startswith("previous plan's move: tendon to")
    assert decision.mode.startswith("fallback-") and decision.mode != "fallback-plan"


def test_fallback_switching_keeps_the_old_behaviour(m2, tmp_path):
    ticks = itertools.count()
    ctrl = MpcController(m2, MpcSettings(horizon=10, deadline=0.5, fallback="switching"),
                         timer=lambda: 1.0 * next(ticks))
    log = tmp_path / "cycles.csv"
    run(ModelRig(m2, seed=6), ctrl, Reference.targets(TARGET), log=log,
        rules=StopRules(max_cycles=10))
    rows = _decided(pd.read_csv(log))
    rows = rows[rows["mode"] != "align"]
    assert (rows["info_fallback_to"] == "switching").all()
    assert (rows["info_plan_rejected"] == "fallback: switching").all()
    assert not (rows["mode"] == "fallback-plan").any()


def test_a_hold_without_an_observation_is_not_a_settled_tip(m2):
    """Held at the target through a dropout: mode no-feedback (the runner does not end the step
    as settled on it); with the tip seen, the same hold is a hold."""
    from mammobot_oc.control import Target
    from mammobot_oc.vision.observation import Observation
    ctrl = MpcController(m2, MpcSettings(horizon=10))
    rig = ModelRig(m2, seed=7, noise_m=0.0)
    result = run(rig, ctrl, Reference.targets(TARGET), rules=StopRules(max_cycles=150))
    assert result.n_converged == 1
    target = Target(TARGET[0])
    seen = ctrl.step(rig.observe(), target, rig.read())
    assert seen.command.mode == "hold" and seen.mode == "hold"
    nan = np.full(3, np.nan)
    unseen = ctrl.step(Observation(rig.clock.t, nan, nan, False, False, 0.0, reason="dropout"),
                       target, rig.read())
    assert unseen.command.mode == "hold" and unseen.mode == "no-feedback"


class _SheathedRig(ModelRig):
    """The stand-in whose catheter bends little while short, as one the stiff sheath still covers
    (the tendon's effect grows as (l / l_free)^2 up to l_free): the model's curvature is too large
    there, and right once the catheter is longer."""

    def __init__(self, plant, *, l_free: float, **kwargs):
        super().__init__(plant, **kwargs)
        self.l_free = l_free

    def _tip(self, l):
        if l <= 0:
            return np.zeros(3)
        return self.plant.tip(l, self.d * min(1.0, (l / self.l_free) ** 2))


def test_curvature_disturbance_does_not_wind_up_on_a_short_stiff_catheter(m2, tmp_path):
    """The offset read off a short catheter that barely bends (-80 1/m unbounded, and the run
    stalled 37 mm away) is held where the corrected model still reaches the target within the
    tendon range; the run converges as the catheter grows."""
    from mammobot_oc.control.model import cc_config
    target = np.array([[15.0, 50.0]]) * 1e-3
    ctrl = MpcController(m2, MpcSettings(horizon=10))
    log = tmp_path / "cycles.csv"
    result = run(_SheathedRig(m2, seed=4, l_free=40e-3), ctrl, Reference.targets(target),
                 log=log, rules=StopRules(max_cycles=250))
    assert result.n_converged == 1
    steps = pd.read_csv(log).query("mode == 'mpc'")
    l_star, kappa_star = cc_config(*target[0])
    P = m2.pressure_pa
    k_max = max(float(ctrl.prediction.curvature(np.array([l_star, d, 0.0]), P, m2.values))
                for d in LIMITS.tendon_range_m)
    k_pressures = steps["info_pressure_pa"].unique()
    # the bound is taken at the observation's pressure and lead: allow their spread
    spread = max(abs(float(ctrl.prediction.curvature(np.array([l_star, LIMITS.tendon_range_m[1],
                                                                 lead]), p, m2.values)) - k_max)
                 for p in k_pressures for lead in (-6e-3, 6e-3))
    assert (steps["info_disturbance_kappa_per_m"] >= kappa_star - k_max - spread - 1e-9).all()
    assert (steps["info_kappa_windup_per_m"].abs() > 0).any()      # the bound was needed
