"""The ``mpc`` controller: a CasADi MPC solved every duty cycle on the identified model. SI units.

Each cycle (:meth:`MpcController.step`):

1. **State**: the catheter length ``l`` of the observed tip (its CC arc length, inverse CC),
   blended with the length predicted from the last executed insertion times the growth
   efficiency ``eta`` (``length_source: observed``; without an observation the prediction, or the
   executor's estimate plus the last known difference); the tendon travel ``d`` from the report;
   the observed catheter lead ``delta_s`` (0 when the sheath is not seen). The executor's length
   counts servo travel, which the everted length lags (insertion drag, roller creep: 33 mm at
   90 mm on the sim rig's twin), so it is used only for the executor's own limits. Each grow
   cycle's observed growth over its executed insertion is a sample of ``eta`` (grow and retract
   apart, filtered; none from the cycle after a reversal, whose play takes part of the move).
2. **Active alignment first**, as the paper and the switching controller do: beyond
   ``align_threshold`` a catheter-only move at the low pressure (``Command(mode="align")``); a
   growth cycle moves catheter and sheath in tandem, so no growth plan can undo a lead, and the
   lead constraint of the problem (soft, slack logged) only keeps plans from making it worse.
   One growth cycle's drift early only while the tip is further than ``early_align_beyond`` from
   the target; toward the target an alignment stops at the target's arc length.
3. **Offset-free feedback by a disturbance estimate** (``disturbance_model: curvature``): the
   curvature of the observed tip minus the model's at the estimated state, filtered
   (``w_k <- w_k + alpha (kappa_obs - kappa(x) - w_k)``), plus an output offset on the tip for
   what is left, both held constant over the horizon. Why this and not a moving-horizon estimate
   of a model gain: the actuator state is measured (encoders, the observed length), so what is
   wrong is the map from state to curvature, and an offset on it corrects any error of that map
   (a wrong stiffness, friction, a base tilt) with one linear filter and no second NLP per cycle;
   at a steady state the prediction equals the observation, so a converged loop has no offset
   whatever the model error. A gain estimate extrapolates better over large moves but corrects
   one error only, and needs excitation to be identifiable. ``disturbance_model: output`` is the
   first version's offset on the tip alone.
4. **Reference**: a reachable ramp toward the target (or through the previewed path of a
   trajectory), :func:`~.mpc_problem.ramp_reference`, minus the disturbance.
5. **Solve** the problem built once (:class:`~.mpc_problem.MpcProblem`), only parameters set,
   warm-started from the shifted previous solution.
6. **Checks before a command**: the solve must succeed, be on time (``deadline``), its plan must be
   feasible (the problem's own check) and its first move must be within the executor's limits
   (per-cycle insertion and tendon travel, tendon and catheter-length ranges, finite). Otherwise
   (``fallback_reason`` in the log says why) the previous feasible plan's move for this cycle
   decides (``fallback: plan``; the plan of a late solve counts from the next cycle, when it has
   finished), re-checked against the limits at the measured state and followed at most
   ``plan_max_age`` cycles; the switching controller only when there is no such plan
   (``fallback_to``: plan | switching; ``plan_rejected``: why not the plan). A switching
   decision is a different kind of move (a 1.4 mm tendon step of its deflect mode once pushed
   the tip 5.6 mm into a phantom's wall after one late solve); the plan's is the MPC's own.

Decision modes: ``mpc``, ``hold``, ``align``, ``fallback-plan``, ``fallback-<switching mode>``;
without an observation the MPC runs on the model with the last disturbance estimate, and a hold
then is ``no-feedback`` (not a settled tip).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable

import numpy as np

from ..hardware.executor import Command
from ..params import P_ATM_PA, ParamSet, load_yaml_mapping, param
from .base import ControlError, Decision, Target
from .model import ControlModel, cc_config
from .mpc_model import PredictionModel, PredictionSettings
from .mpc_problem import SOLVERS, MpcBounds, MpcProblem, MpcSolution, MpcWeights, ramp_reference
from .switching import SwitchingController, SwitchingSettings, catheter_lead

__all__ = ["MpcSettings", "MpcController", "load_mpc_settings", "check_move"]


@dataclasses.dataclass(frozen=True)
class MpcSettings(ParamSet):
    """Horizon, weights, solver and feedback of the MPC (``controllers/mpc.yaml``)."""

    kind = "MPC settings"

    model: str = param("M2", "", "registered model the prediction uses")
    horizon: int = param(20, "1", "duty cycles in the horizon", bounds=(2, 200))
    solver: str = param("rti", "", "ipopt | fatrop | sqpmethod | rti")
    jit: bool = param(False, "", "compile the problem to C once per process (gcc)")
    max_iter: int = param(30, "1", "iterations of the full solvers", bounds=(1, 1000))
    weight_tip: float = param(1.0, "1", "running tip error weight, per mm^2", bounds=(0.0, 1e6))
    weight_terminal: float = param(10.0, "1", "terminal tip error weight, per mm^2",
                                   bounds=(0.0, 1e6))
    weight_insert: float = param(0.02, "1", "insertion increment weight, per mm^2",
                                 bounds=(0.0, 1e6))
    weight_tendon: float = param(0.2, "1", "tendon increment weight, per mm^2", bounds=(0.0, 1e6))
    slack_linear: float = param(100.0, "1", "alignment slack weight, per mm", bounds=(0.0, 1e9))
    slack_quadratic: float = param(100.0, "1", "alignment slack weight, per mm^2",
                                   bounds=(0.0, 1e9))
    align_threshold: float = param(6e-3, "m", "catheter-sheath lead that starts alignment",
                                   bounds=(0.0, 1.0), open_lower=True, source="paper III-E",
                                   edge_unit="mm")
    early_align_beyond: float = param(2e-3, "m", "alignment starts before the lead reaches the "
                                      "threshold (one growth cycle's drift early) only while the "
                                      "tip is further than this from the target",
                                      bounds=(0.0, 1.0), edge_unit="mm")
    disturbance_gain: float = param(0.5, "1", "disturbance filter gain alpha per cycle",
                                    bounds=(0.0, 1.0), open_lower=True)
    disturbance_model: str = param("curvature", "", "curvature (an offset on the model's "
                                   "curvature) | output (an offset on the tip)")
    curvature_min_length: float = param(10e-3, "m", "the curvature disturbance is estimated "
                                        "only from tips of a catheter at least this long",
                                        bounds=(0.0, 1.0), edge_unit="mm")
    length_source: str = param("observed", "", "observed (the catheter length of the observed "
                               "tip, inverse CC, with the executor's as the prediction between "
                               "observations) | executor (the executor's estimate only)")
    length_gain: float = param(0.7, "1", "weight of the observed length against the predicted "
                               "one per cycle", bounds=(0.0, 1.0), open_lower=True)
    efficiency_gain: float = param(0.3, "1", "filter gain of the growth-efficiency estimate "
                                   "(growth per commanded insertion, grow and retract apart); 0: "
                                   "fixed at 1", bounds=(0.0, 1.0))
    deadline: float = param(0.5, "s", "a solve later than this falls back to switching",
                            bounds=(0.0, 1e3), edge_unit="ms")
    min_move: float = param(0.01e-3, "m", "smaller increments are not sent (below a servo tick)",
                            bounds=(0.0, 1e-3), edge_unit="mm")
    align_waypoint_lead: float = param(3e-3, "m", "on a path, an alignment toward the target is "
                                       "made from this lead on (before the threshold)",
                                       bounds=(0.0, 1.0), edge_unit="mm")
    align_waypoint_short: float = param(0.5e-3, "m", "on a path, an alignment toward a waypoint "
                                        "stops this far (arc length) before it",
                                        bounds=(0.0, 0.1), edge_unit="mm")
    align_waypoint_allowance: float = param(1.5e-3, "m", "on a path, the lead may pass the "
                                            "threshold by this much while a waypoint closer "
                                            "than the approach is reached",
                                            bounds=(0.0, 0.1), edge_unit="mm")
    arrive_fraction: float = param(0.3, "1", "the reference's last cycle into a path's waypoint "
                                   "moves at most this fraction of the per-cycle limit",
                                   bounds=(0.0, 1.0), open_lower=True)
    tendon_play: float = param(0.0, "m", "half-width of the tendon drive's play (backlash): "
                               "the first value of its estimate, which the tendon commands "
                               "compensate", bounds=(0.0, 2e-3), source="PHYSICS 0-0.3 mm",
                               edge_unit="mm")
    tendon_play_gain: float = param(0.5, "1", "filter gain of the play estimate from the "
                                    "curvature's response at each tendon reversal (0: fixed)",
                                    bounds=(0.0, 1.0))
    tendon_phase: str = param("low", "", "duty-cycle phase the tendon moves in (high | low)")
    fallback: str = param("plan", "", "what decides when this cycle's solve cannot: plan (the "
                          "previous valid plan's next move, re-checked against the limits; the "
                          "switching controller only when there is none) | switching (the "
                          "latched switching controller always)")
    plan_max_age: int = param(5, "1", "a previous plan is followed at most this many cycles "
                              "after the solve that made it (open loop beyond that: switching)",
                              bounds=(1, 200))

    def check_consistency(self) -> list[str]:
        errors = []
        if self.solver not in SOLVERS:
            errors.append(f"solver must be one of {', '.join(SOLVERS)}, got {self.solver!r}")
        if self.tendon_phase not in ("high", "low"):
            errors.append(f"tendon_phase must be high or low, got {self.tendon_phase!r}")
        if self.fallback not in ("plan", "switching"):
            errors.append(f"fallback must be plan or switching, got {self.fallback!r}")
        if self.disturbance_model not in ("curvature", "output"):
            errors.append(f"disturbance_model must be curvature or output, got "
                          f"{self.disturbance_model!r}")
        if self.length_source not in ("observed", "executor"):
            errors.append(f"length_source must be observed or executor, got "
                          f"{self.length_source!r}")
        return errors

    def weights(self) -> MpcWeights:
        return MpcWeights(self.weight_tip, self.weight_terminal, self.weight_insert,
                          self.weight_tendon, self.slack_linear, self.slack_quadratic)


def load_mpc_settings(path, section: str = "mpc") -> MpcSettings:
    """The settings of ``section`` in an ``mpc.yaml``."""
    data = load_yaml_mapping(path)
    if section not in data:
        raise ControlError(f"{path}: no controller section {section!r} (sections: "
                           f"{', '.join(data)})")
    return MpcSettings.from_dict(data[section] or {}, source=f"{path}: {section}")


#: A shortened alignment (toward the target, see ``step``) moves at least this much (m); below
#: it the full alignment is made (the lead must come down).
ALIGN_MIN_MOVE_M = 1e-3

#: Alignment starts this much (m) before the threshold besides one cycle's expected lead drift.
ALIGN_MARGIN_M = 0.2e-3

#: A first move may exceed a limit by this much (m) and still be the limit: solvers stop within
#: 1e-9 m of an active bound; anything more is a wrong output, not rounding.
LIMIT_SLACK_M = 1e-9


def check_move(move_m, x0_m, limits, catheter_length_m: float | None = None) -> str:
    """Why the increments ``move_m = (du_l, du_d)`` from state ``x0_m`` break ``limits`` ("" if not).

    ``catheter_length_m``: the executor's catheter length estimate the range applies to (default
    the state's ``l``)."""
    du_l, du_d = (float(v) for v in np.asarray(move_m, float).ravel()[:2])
    l = float(x0_m[0]) if catheter_length_m is None else float(catheter_length_m)
    d = float(x0_m[1])
    if not (math.isfinite(du_l) and math.isfinite(du_d)):
        return f"non-finite move ({du_l}, {du_d})"
    eps = LIMIT_SLACK_M
    if abs(du_l) > limits.insert_per_cycle_m + eps:
        return (f"insertion {du_l * 1e3:.4g} mm beyond the per-cycle "
                f"{limits.insert_per_cycle_m * 1e3:.4g} mm")
    if abs(du_d) > limits.tendon_per_cycle_m + eps:
        return (f"tendon {du_d * 1e3:.4g} mm beyond the per-cycle "
                f"{limits.tendon_per_cycle_m * 1e3:.4g} mm")
    lo, hi = limits.tendon_range_m
    if not lo - eps <= d + du_d <= hi + eps:
        return f"tendon to {(d + du_d) * 1e3:.4g} mm outside [{lo * 1e3:.4g}, {hi * 1e3:.4g}] mm"
    lo, hi = limits.catheter_length_range_m
    if not lo - eps <= l + du_l <= hi + eps:
        return f"catheter to {(l + du_l) * 1e3:.4g} mm outside [{lo * 1e3:.4g}, {hi * 1e3:.4g}] mm"
    return ""


#: A pull whose effective value (``PredictionModel.effective_pull``) is below ``1 -`` this of the
#: drive's is in the model's saturation; no curvature disturbance is read from such a state.
PULL_SATURATED = 0.01

#: Bounds of the growth-efficiency estimate (growth per commanded insertion) and the smallest
#: executed insertion (m) a sample of it is taken from.
EFFICIENCY_RANGE = (0.05, 1.5)

#: Cycles after a tendon reversal over which the output's response is read for the play estimate.
PLAY_RECORD_CYCLES = 4
EFFICIENCY_MIN_MOVE_M = 0.2e-3


class MpcController:
    """The MPC on an identified :class:`ControlModel` (implements the ``Controller`` protocol).

    Parameters
    ----------
    model
        The identified model (the fallback switching controller uses the same).
    settings
        :class:`MpcSettings`.
    name
        Shown in logs.
    timer
        Measures each solve (s); injectable so that a test can force a late solve without
        depending on the machine's speed.
    prediction_settings
        Regularisation of the prediction model near the retracted start.
    """

    #: trajectories are followed as paths (the runner's path mode, ``Reference.followed_as_path``)
    follows_paths = True

    log_fields = ("solver", "status", "success", "iterations", "solve_wall_ms", "solve_cpu_ms",
                  "cost", "slack_mm", "violation_mm", "retried", "fallback_reason",
                  "disturbance_x_mm", "disturbance_y_mm", "disturbance_kappa_per_m",
                  "eta_grow", "eta_retract", "lead_drift", "l_m", "l_exec_m", "d_m",
                  "pressure_pa", "move_insert_mm", "move_tendon_mm", "fallback_to", "plan_age",
                  "plan_rejected", "kappa_windup_per_m", "tendon_out_mm", "tendon_play_mm",
                  "out_of_reach")

    def __init__(self, model: ControlModel, settings: MpcSettings | None = None, *,
                 name: str = "mpc", timer: Callable[[], float] = time.perf_counter,
                 prediction_settings: PredictionSettings | None = None):
        self.model = model
        self.settings = MpcSettings() if settings is None else settings
        self.name = name
        self.timer = timer
        s = self.settings
        self.prediction = PredictionModel(model.model, prediction_settings)
        self.problem = MpcProblem(self.prediction, s.horizon, s.solver, jit=s.jit,
                                  max_iter=s.max_iter)
        # the retry's solver is built now, not at the first failed solve: built then (0.05 s
        # of CPU, most of a second of wall time on the loaded machine) it made that retry late,
        # and the late cycle fell back to switching (a 1.4 mm deflection on the phantom)
        self.problem.robust_solver
        self.fallback = SwitchingController(
            model, SwitchingSettings(variant="latched", model=model.name,
                                     align_threshold=s.align_threshold,
                                     tendon_phase=s.tendon_phase), name=f"{name}-fallback")
        self.limits = None
        self.bounds: MpcBounds | None = None
        self.weights = s.weights()
        self.params = np.asarray(model.values, float)
        self.disturbance_ = np.zeros(2)
        self.curvature_disturbance_ = 0.0
        self.efficiency_ = {"grow": 1.0, "retract": 1.0}
        self.lead_drift_ = 0.0
        self.fallbacks_ = 0
        self.plan_fallbacks_ = 0
        #: the last feasible plan: ``{"inputs": (N, 2) [m], "age": cycles since its solve}``
        self._plan: dict | None = None
        self._seen = False
        self._last = None       # (lead, l_exec) after the last grow command, for the drift
        self._moved = None      # ("grow" | "align" | "other", executed insertion) of the last cycle
        self._l_hat = None      # the catheter length estimate of the last cycle [m]
        self._l_obs = None      # the observed length of the last cycle (None: not observed)
        self._length_offset = 0.0
        self._grow_sign = 0     # direction of the last grow cycle's insertion (0: none yet)
        self._kappa_seen = False
        # the tendon drive's play: its half-width estimate and the drive's output behind it
        # (properties of the robot: kept from one target to the next)
        self.play_ = float(self.settings.tendon_play)
        self._tendon_out = None  # estimated drive output after the play [m]
        self._tendon_side = 0    # direction of the last tendon move (+1 pull, -1 release)
        self._reversal = None    # what a reversal cycle's command was, for the play estimate

    def describe(self) -> dict:
        return {"name": self.name, "settings": self.settings.to_dict(),
                "model": self.model.describe(), "problem_key": self.problem.key}

    def reset(self, report, limits) -> None:
        self.limits = limits
        self.bounds = MpcBounds.from_limits(limits, self.settings.align_threshold)
        self.fallback.reset(report, limits)
        self.problem.reset()
        self._plan = None
        self.disturbance_ = np.zeros(2)
        self.curvature_disturbance_ = 0.0
        self._seen = False
        self._kappa_seen = False
        self._last = None
        self._moved = None
        self._l_hat = None
        self._l_obs = None
        self._length_offset = 0.0
        # the growth efficiency and the lead drift are properties of the robot, not of a target:
        # they are kept from one target to the next

    # ------------------------------------------------------------------ one cycle
    def _pressure(self, report) -> float:
        p_abs = getattr(report, "pressure_abs", float("nan"))
        if p_abs is not None and math.isfinite(p_abs) and not getattr(report, "vented", False):
            return float(p_abs) - P_ATM_PA
        return float(self.model.pressure_pa)

    def _exec_length(self, report) -> float:
        lo, hi = self.limits.catheter_length_range_m
        return min(max(float(report.catheter_length_m), lo), hi)

    def _length(self, observation, report) -> tuple[float, float]:
        """``(l, kappa_obs)``: the catheter length the prediction starts from, and the curvature
        of the observed tip (NaN when not observed).

        ``length_source: observed``: the executor's estimate counts servo travel, and the
        everted length lags it (insertion drag, creep; 33 mm short at 90 mm on the sim rig's
        twin); the arc length of the observed tip (inverse CC) measures it. Between two
        observations the length is predicted by the last executed insertion times the growth
        efficiency, and blended with the observation by ``length_gain``; each grow cycle's
        observed growth over its executed insertion is a sample of the efficiency (grow and
        retract apart, filtered by ``efficiency_gain``)."""
        s = self.settings
        l_exec = self._exec_length(report)
        kind, moved = self._moved if self._moved is not None else ("other", 0.0)
        eta = self.efficiency_["grow" if moved >= 0 else "retract"]
        l_pred = None
        if self._l_hat is not None and kind == "grow":
            l_pred = self._l_hat + eta * moved
        elif self._l_hat is not None and kind == "other":
            l_pred = self._l_hat
        kappa_obs = float("nan")
        if s.length_source == "executor":
            return l_exec, self._observed_curvature(observation)
        if observation.valid and np.all(np.isfinite(observation.catheter_tip[:2])):
            tip = np.asarray(observation.catheter_tip, float)
            l_obs, kappa_obs = cc_config(float(tip[0]), float(tip[1]))
            # no sample from the first cycle after the insertion reversed: the drives' play and
            # the sheath's turnaround take part of it (seen: one such cycle pulled the growth
            # estimate from 0.55 to 0.15 on the sim rig's square)
            reversed_ = self._grow_sign != 0 and np.sign(moved) != self._grow_sign
            if (kind == "grow" and self._l_obs is not None and s.efficiency_gain > 0
                    and abs(moved) >= EFFICIENCY_MIN_MOVE_M and not reversed_):
                which = "grow" if moved > 0 else "retract"
                sample = float(np.clip((l_obs - self._l_obs) / moved, *EFFICIENCY_RANGE))
                self.efficiency_[which] += s.efficiency_gain * (sample - self.efficiency_[which])
            l = l_obs if l_pred is None else l_pred + s.length_gain * (l_obs - l_pred)
            self._l_obs = l_obs
            if kind == "grow" and abs(moved) >= EFFICIENCY_MIN_MOVE_M:
                self._grow_sign = int(np.sign(moved))
        else:
            l = l_pred if l_pred is not None else l_exec + self._length_offset
            self._l_obs = None
        lo, hi = self.limits.catheter_length_range_m
        l = min(max(l, lo), hi)
        self._length_offset = l - l_exec
        self._l_hat = l
        return l, kappa_obs

    @staticmethod
    def _observed_curvature(observation) -> float:
        if observation.valid and np.all(np.isfinite(observation.catheter_tip[:2])):
            tip = np.asarray(observation.catheter_tip, float)
            return cc_config(float(tip[0]), float(tip[1]))[1]
        return float("nan")

    def _update_drift(self, lead: float, l_exec: float) -> None:
        """Lead change per metre of commanded growth over the last grow cycle (filtered, bounded)."""
        if self._last is not None and math.isfinite(lead):
            lead0, l0 = self._last
            grown = l_exec - l0
            if abs(grown) > 0.2e-3 and math.isfinite(lead0):
                rate = (lead - lead0) / grown
                self.lead_drift_ += 0.3 * (float(np.clip(rate, -0.5, 0.5)) - self.lead_drift_)
        self._last = None

    def _remember(self, command: Command, report_before) -> None:
        """What the command will move (the executed insertion is read from the next report)."""
        self._moved = (command.mode if command.mode in ("grow", "align") else "other",
                       float(command.insert_m))

    def step(self, observation, target: Target, report) -> Decision:
        if self.limits is None:
            raise ControlError(f"{self.name}: step() before reset(report, limits)")
        s, lim = self.settings, self.limits
        if self._moved is not None and getattr(report, "executed", None) is not None:
            # the insertion the executor really made (it may clip)
            self._moved = (self._moved[0], float(report.executed.insert_m))
        lead = catheter_lead(observation)
        l_exec = self._exec_length(report)
        l, kappa_obs = self._length(observation, report)
        u = min(max(float(report.tendon_travel_m), lim.tendon_range_m[0]), lim.tendon_range_m[1])
        d = self._play_output(u, report, l, kappa_obs, lead)
        x0 = np.array([l, d, lead if math.isfinite(lead) else 0.0])
        self._update_drift(lead, l_exec)
        P = self._pressure(report)
        # what a tendon command needs to cross the play (_command, for the plan and its fallback)
        self._play_ctx = (u, x0.copy(), kappa_obs, P)
        params = self.params
        info: dict[str, Any] = {"solver": s.solver, "l_m": x0[0], "l_exec_m": l_exec,
                                "d_m": x0[1], "pressure_pa": P, "fallback_reason": "",
                                "fallback_to": ""}
        if self._plan is not None:
            self._plan["age"] += 1

        distance = observation.tip_distance_m
        # align before the next growth cycle would carry the lead past the threshold: the lead
        # constraint of the problem would otherwise hold the growth at the threshold's edge
        # (seen on the sim rig: 5.996 mm of a 6 mm threshold, growth stopped, never aligned).
        # Not in the final approach: there the growth left is small, and an alignment (a 3.5 mm
        # catheter-only move) threw a tip 0.05 mm from its target 3 mm off (sim rig, grid)
        error = (float(np.hypot(*(np.asarray(observation.catheter_tip, float)[:2]
                                  - np.asarray(target.position, float)[:2])))
                 if observation.valid else math.inf)
        move = self._alignment(observation, target, l, lead, distance, error)
        if move is not None:
            self.problem.reset()     # the plan no longer starts where the executor will be
            self._plan = None
            command = Command(mode="align", insert_m=move)
            self._remember(command, report)
            # an alignment changes the lead, which changes the bending the model does not see
            # (the sheath stiffens what it covers): the next observation starts the
            # disturbance estimates afresh instead of being averaged with the stale ones
            self._seen = False
            return Decision(command, "align", None, info)

        if observation.valid:
            # the curvature read off a tip is ill-conditioned on a short catheter (tip noise
            # sigma maps to about 2 sigma / l^2: 100 1/m at 2 mm for 0.2 mm): below
            # curvature_min_length the output offset alone corrects (on vision-sim the estimate
            # from the first seen tips was -160 1/m and two targets stalled 15-21 mm away)
            # nor from a state whose tendon pull the model saturates (d beyond the pull the free
            # length can take up, mpc_model's regularisation): there the model's curvature is
            # its cap, not the identified model, and an offset read against it is no model error
            d_eff = float(self.prediction.effective_pull(x0[0], x0[1]))
            saturated_pull = x0[1] > 0.0 and d_eff < (1.0 - PULL_SATURATED) * x0[1]
            if (s.disturbance_model == "curvature" and math.isfinite(kappa_obs)
                    and x0[0] >= s.curvature_min_length and not saturated_pull):
                raw_k = kappa_obs - float(self.prediction.curvature(x0, P, params))
                if not self._seen or not self._kappa_seen:
                    self.curvature_disturbance_ = raw_k
                    self._kappa_seen = True
                else:
                    self.curvature_disturbance_ += s.disturbance_gain * (
                        raw_k - self.curvature_disturbance_)
            tip_model = np.asarray(self.prediction.tip_disturbed(
                x0, P, params, self.curvature_disturbance_)).ravel()
            raw = np.asarray(observation.catheter_tip, float)[:2] - tip_model
            if not self._seen:
                self.disturbance_ = raw
            else:
                self.disturbance_ = self.disturbance_ + s.disturbance_gain * (raw - self.disturbance_)
            self._seen = True
        w_k_bounds = self._curvature_bounds(target, x0, P, params)
        if w_k_bounds is not None:
            bounded = float(np.clip(self.curvature_disturbance_, *w_k_bounds))
            info["kappa_windup_per_m"] = self.curvature_disturbance_ - bounded
            self.curvature_disturbance_ = bounded
        w, w_k = self.disturbance_, self.curvature_disturbance_
        info.update(disturbance_x_mm=1e3 * w[0], disturbance_y_mm=1e3 * w[1],
                    disturbance_kappa_per_m=w_k, lead_drift=self.lead_drift_,
                    eta_grow=self.efficiency_["grow"], eta_retract=self.efficiency_["retract"])

        position = np.asarray(target.position, float)[:2]
        targets = [position]
        if target.preview is not None:
            targets += [np.asarray(pt, float)[:2] for pt in target.preview]
        # the growth efficiency of the direction the catheter must move to reach the target
        l_target = cc_config(float(position[0]), float(position[1]))[0]
        eta = self.efficiency_["grow" if l_target >= l else "retract"]
        # the drive's output (the state's d) reaches the tendon range's ends less the play: the
        # servo stops at the ends (a plan for more pull than that held the tip short, settled)
        limits_m = dataclasses.replace(self.bounds, tendon_range_m=self._output_range())
        if target.preview is not None and len(target.preview) > 0:
            limits_m = dataclasses.replace(limits_m, align_threshold_m=s.align_threshold
                                           + s.align_waypoint_allowance)
        ramp: dict = {}
        ref_model, ramp_states = ramp_reference(self.prediction, x0, np.array(targets) - w,
                                                horizon=s.horizon, pressure_pa=P,
                                                model_params=params, bounds=limits_m,
                                                return_states=True, curvature_offset=w_k,
                                                eta=eta, arrive_fraction=s.arrive_fraction,
                                                report=ramp)
        # the target itself out of the corrected model's reach: the reference stops at the
        # nearest tip the tendon range allows at the target's arc length (logged)
        info["out_of_reach"] = int(0 in ramp["unreachable"])
        reference = ref_model + w
        travel = float(report.insert_travel_m)
        p = self.problem.parameters(disturbance_m=w, reference_m=reference, pressure_pa=P,
                                    model_params=params, rho=self.lead_drift_,
                                    weights=self.weights, travel_offset_m=travel - l / eta,
                                    curvature_disturbance=w_k, eta=eta)
        bounds = self.problem.bounds(limits_m, x0, estimate_offset_m=travel - l_exec)
        c0 = time.process_time()
        sol = self.problem.solve(p, bounds, guess_states=ramp_states, timer=self.timer)
        retried = False
        if not sol.success:
            # once more from the ramp (feasible by construction) instead of the shifted plan, by
            # the interior-point QP solver: what failed was nearly always qrqp on a degenerate QP
            # (a "converged" step outside the bounds), which the same QP solver repeats from any
            # start (5 % of the cycles fell back to switching that way)
            self.problem.reset()
            first = sol
            sol = self.problem.solve(p, bounds, guess_states=ramp_states, timer=self.timer,
                                     robust=True)
            sol = dataclasses.replace(sol, solve_s=first.solve_s + sol.solve_s,
                                      iterations=first.iterations + sol.iterations)
            retried = True
        info.update(status=sol.status, success=sol.success, iterations=sol.iterations,
                    solve_wall_ms=1e3 * sol.solve_s, solve_cpu_ms=1e3 * (time.process_time() - c0),
                    cost=sol.cost, slack_mm=1e3 * sol.slack_m,
                    violation_mm=sol.violation_mm, retried=retried)

        reason = self._rejection(sol, x0, l_exec)
        previous = self._plan
        if sol.success and not reason.startswith("limits"):
            # a feasible plan is the next cycles' fallback, a late one included: by the next
            # cycle it has finished, and its second move is the move it planned for then
            self._plan = {"inputs": np.array(sol.inputs_m, float), "age": 0}
        elif reason:
            # a failed solve or a first move outside the limits: the plan must not seed the
            # next solve (the previous plan, if any, stays the fallback)
            self.problem.reset()
        if reason:
            return self._fall_back(observation, target, report, info, reason, previous, x0,
                                   l_exec, lead)
        command = self._command(sol.first_move, info, lead, l_exec)
        self._remember(command, report)
        predicted = np.append(sol.predicted_tips_m[1], 0.0)
        # a hold decided on the model alone (no observation this cycle: a dropout) is not a
        # settled tip: the runner must not end the step on it ("settled" stopped a sim-rig run
        # 0.37 mm from its target, held through a 4-cycle dropout, as not converged)
        if command.mode != "hold":
            mode = "mpc"
        else:
            mode = "hold" if observation.valid else "no-feedback"
        return Decision(command, mode, predicted, info)

    def _command(self, move, info, lead: float, l_exec: float) -> Command:
        """The command of the increments ``move = (du_l, du_d)`` [m] (checked by the caller)."""
        s, lim = self.settings, self.limits
        du_l, du_d = (float(v) for v in np.asarray(move, float).ravel()[:2])
        du_l = 0.0 if abs(du_l) < s.min_move else float(np.clip(du_l, -lim.insert_per_cycle_m,
                                                                 lim.insert_per_cycle_m))
        u, x0, kappa_obs, P = self._play_ctx
        du_d = 0.0 if abs(du_d) < s.min_move else self._through_play(du_d, u, x0, kappa_obs, P)
        info.update(move_insert_mm=1e3 * du_l, move_tendon_mm=1e3 * du_d,
                    tendon_out_mm=1e3 * x0[1], tendon_play_mm=1e3 * self.play_)
        if du_l != 0.0:
            self._last = (lead, l_exec)
            return Command(mode="grow", insert_m=du_l, tendon_m=du_d, tendon_phase=s.tendon_phase)
        if du_d != 0.0:
            return Command(mode="steer", tendon_m=du_d)
        return Command()

    def _plan_move(self, plan: dict | None, x0: np.ndarray, l_exec: float):
        """``(move, "")`` of the previous plan for this cycle, or ``(None, why not)``."""
        if self.settings.fallback != "plan":
            return None, "fallback: switching"
        if plan is None:
            return None, "no previous plan"
        age = int(plan["age"])
        inputs = plan["inputs"]
        if age > self.settings.plan_max_age or age >= len(inputs):
            return None, (f"previous plan {age} cycles old (at most "
                          f"{min(self.settings.plan_max_age, len(inputs) - 1)})")
        move = inputs[age]
        why = check_move(move, x0, self.limits, catheter_length_m=l_exec)
        if why:
            return None, f"previous plan's move: {why}"
        return move, ""

    def _curvature_bounds(self, target: Target, x0, P: float, params):
        """``(lo, hi)``: the curvature disturbances with which the corrected model still reaches
        the target's curvature within the tendon range (anti-windup), or None (output model).

        The estimate is the curvature offset at the current state, and the controller applies
        it at the target's configuration too. Where the plant bends far less than the model (a
        short catheter the stiff sheath still covers: sim-rig twins at 10-13 mm long, observed
        0-10 1/m against the model's 20-40) the offset can ask there for more than the tendon's
        whole range; the target's configuration is then clipped, the ramp reference is shifted
        by what it misses (20 mm laterally at a 11 mm long catheter), the plan pulls the tendon
        to its end, where the model saturates, and the offset winds up further (-130 1/m):
        bench target samples 4, 12, 13 stalled 30 mm from a target the switching controller
        reached. Held within these bounds (conditional integration), the corrected model keeps
        the target reachable; the output offset takes the rest, and the estimate follows the
        plant as the catheter grows."""
        if self.settings.disturbance_model != "curvature":
            return None
        tgt = np.asarray(target.position, float)
        l_star, kappa_star = cc_config(float(tgt[0]), float(tgt[1]))
        lo_d, hi_d = self._output_range()
        k = [float(self.prediction.curvature(np.array([l_star, d, x0[2]]), P, params))
             for d in (lo_d, hi_d)]
        lo, hi = kappa_star - max(k), kappa_star - min(k)
        return (lo, hi) if lo <= hi else None

    def _output_range(self) -> tuple[float, float]:
        """The range of the tendon drive's output [m]: the servo's range less the play at each
        end (pulled to the servo's end, the output stops the play's half-width short of it)."""
        lo, hi = self.limits.tendon_range_m
        w = min(self.play_, 0.25 * (hi - lo))
        return lo + w, hi - w

    def _play_output(self, u: float, report, l: float, kappa_obs: float, lead: float) -> float:
        """The tendon drive's output behind its play [m], the state the prediction bends with.

        The executor reports the servo's travel ``u``; the tendon follows it only outside a
        dead band (the play, half-width ``w``): ``b <- clip(b, u - w, u + w)``. A tendon move
        that reverses the last one bends nothing until the servo has crossed ``2 w`` (on the
        sim rig's twin three cycles of 0.08 mm moves left the tip where it was, then it jumped
        0.33 mm; the curvature disturbance had meanwhile taken the play for a model error).
        ``w`` is estimated at each reversal (:meth:`_estimate_play`)."""
        if self._reversal is not None:
            self._estimate_play(u, l, kappa_obs)
        w = self.play_
        b = u if self._tendon_out is None else self._tendon_out
        self._tendon_out = b = min(max(b, u - w), u + w)
        moved = float(getattr(getattr(report, "executed", None), "tendon_m", 0.0) or 0.0)
        if abs(moved) >= self.settings.min_move:
            self._tendon_side = int(np.sign(moved))
        return b

    def _through_play(self, move: float, u: float, x0, kappa_obs: float, P: float) -> float:
        """The servo move [m] that moves the drive's output by the planned ``move``: beyond
        the play's far edge when it reverses (the inverse of the play operator), within the
        per-cycle limit and the tendon's range. A reversal starts a record for the estimate."""
        lim, w, b = self.limits, self.play_, float(x0[1])
        u_new = b + move + math.copysign(w, move)
        u_new = min(max(u_new, lim.tendon_range_m[0]), lim.tendon_range_m[1])
        du = float(np.clip(u_new - u, -lim.tendon_per_cycle_m, lim.tendon_per_cycle_m))
        rev = self._reversal
        if rev is not None and np.sign(du) != rev["sign"]:
            self._reversal = None            # turned again before the output moved: no sample
        elif (rev is None and self.settings.tendon_play_gain > 0 and self._tendon_side != 0
                and du != 0.0 and np.sign(du) != self._tendon_side and math.isfinite(kappa_obs)
                and x0[0] >= self.settings.curvature_min_length):
            self._reversal = {"x0": np.array(x0, float), "u": u, "sign": float(np.sign(du)),
                              "kappa": kappa_obs, "P": P, "cycles": 0}
        return du

    def _estimate_play(self, u: float, l: float, kappa_obs: float) -> None:
        """A sample of the play's half-width after a reversal: the output move the observed
        curvature change shows (beyond what the length change explains, through the model's
        sensitivity to the pull) against the servo's travel since the reversal; what the output
        did not follow was the dead band, ``2 w``. While the output has not moved, half the
        servo's travel bounds ``w`` from below (the record is kept for the next cycles, up to
        ``PLAY_RECORD_CYCLES``)."""
        rev = self._reversal
        rev["cycles"] += 1
        travel = (u - rev["u"]) * rev["sign"]
        if (not math.isfinite(kappa_obs) or travel < self.settings.min_move
                or rev["cycles"] > PLAY_RECORD_CYCLES):
            self._reversal = None
            return
        x_prev, sign, P, params = rev["x0"], rev["sign"], rev["P"], self.params
        k = self.prediction.curvature
        base = np.array([l, x_prev[1], x_prev[2]])
        probe = max(travel, 0.05e-3)
        slope = (float(k(base + np.array([0.0, sign * probe, 0.0]), P, params))
                 - float(k(base, P, params))) / probe
        if not abs(slope) > 1.0:          # 1/m per m of pull: too flat to read the pull off
            self._reversal = None
            return
        length_part = float(k(base, P, params)) - float(k(x_prev, P, params))
        followed = float(np.clip((kappa_obs - rev["kappa"] - length_part) / slope, 0.0, travel))
        if followed > self.settings.min_move:
            sample = 0.5 * (travel - followed)
            self._reversal = None
        elif 0.5 * travel > self.play_:
            sample = 0.5 * travel            # still in the band: at least this wide
        else:
            return
        self.play_ += self.settings.tendon_play_gain * (min(sample, 2e-3) - self.play_)
        # the output the observation shows, re-anchored within the new dead band
        self._tendon_out = x_prev[1] + sign * followed

    def _alignment(self, observation, target: Target, l: float, lead: float, distance: float,
                   error: float) -> float | None:
        """The catheter-only move of an alignment this cycle [m], or None (no alignment).

        Forced when the catheter-sheath distance would pass the threshold within the next growth
        cycle (one cycle's expected drift early, only while the tip is further than
        ``early_align_beyond`` from a target it must converge on; always on a path's waypoint,
        which is passed, not converged on). An alignment moves the tip along the robot: toward
        the target it stops at the target's arc length instead of jumping past it (a 3.5 mm
        retraction threw the tip 1.8 mm past a square's point, which then had to be grown back
        to), and on a path ``align_waypoint_short`` before it, so that the growth cycles after
        it (which see the bending the new lead gives) make the arrival; a waypoint closer than
        that is reached first (the lead up to ``align_waypoint_allowance`` past the threshold).

        On a path it is also the fastest way to move the catheter: a growth cycle grows the
        sheath by the commanded insertion and the catheter by ``eta`` of it (0.15-0.6 on the sim
        rig's twin, the tail's drag), so the lead drifts about 0.5 mm per cycle and an alignment
        is due every 5-6 cycles. Forced at the threshold, it came where its move was off the
        path (along the robot while the path ran across it: a 3 mm jump off the square's top
        side, grown back to and the point passed at the tolerance's edge). So on a path an
        alignment is also made as soon as the lead reaches ``align_waypoint_lead`` and its move
        goes toward the target by at least ``ALIGN_MIN_MOVE_M``: the catheter then catches up
        where the path needs it to move anyway."""
        s, lim = self.settings, self.limits
        if not (math.isfinite(distance) and math.isfinite(lead)):
            return None
        path = target.preview is not None and len(target.preview) > 0
        margin = (abs(self.lead_drift_) * lim.insert_per_cycle_m + ALIGN_MARGIN_M
                  if (path or error > s.early_align_beyond) else 0.0)
        full = float(np.clip(-lead, -lim.align_per_cycle_m, lim.align_per_cycle_m))
        to_go = math.nan
        if observation.valid:
            tgt = np.asarray(target.position, float)
            to_go = cc_config(float(tgt[0]), float(tgt[1]))[0] - l
        toward = math.isfinite(to_go) and to_go * full > 0
        short = s.align_waypoint_short if path else 0.0
        if distance > s.align_threshold - margin:
            if not path:
                if toward and abs(full) > abs(to_go) >= ALIGN_MIN_MOVE_M:
                    return to_go
                return full
            room = abs(to_go) - short if toward else -math.inf
            if room >= ALIGN_MIN_MOVE_M:
                return math.copysign(min(abs(full), room), full)
            # a waypoint near (closer than the approach along the robot, or within
            # early_align_beyond) is reached first and the alignment waits until it is passed,
            # the lead meanwhile up to align_waypoint_allowance past the threshold (the
            # problem's lead bound on a path). A short catheter-only move does not make the
            # arrival: 0.2 mm alignments did not move the tip at all (the insertion's play and
            # compliance); holding at the threshold left the point 0.35-0.49 mm short
            # (converged there); a full alignment threw a tip 0.07 mm from its point 3 mm off
            near = error <= s.early_align_beyond or toward
            if near and distance <= s.align_threshold + s.align_waypoint_allowance - ALIGN_MARGIN_M:
                return None
            # as for a target: toward it the alignment stops at its arc length (a full one threw
            # a tip 1.5 mm short of its point 2 mm past it, and back, on a perturbed twin whose
            # growth cycles moved the catheter by 0.1 of the insertion)
            if toward and abs(full) > abs(to_go) >= ALIGN_MIN_MOVE_M:
                return to_go
            return full
        if path and toward and abs(lead) >= s.align_waypoint_lead:
            room = abs(to_go) - short
            if room >= ALIGN_MIN_MOVE_M:
                return math.copysign(min(abs(full), room), full)
        return None

    def _rejection(self, sol: MpcSolution, x0: np.ndarray, l_exec: float) -> str:
        """Why this solve must not become a command ("" if it may)."""
        if not sol.success:
            return f"solver: {sol.status}"
        if sol.solve_s > self.settings.deadline:
            return (f"late: {sol.solve_s * 1e3:.3g} ms > deadline "
                    f"{self.settings.deadline * 1e3:.3g} ms")
        why = check_move(sol.first_move, x0, self.limits, catheter_length_m=l_exec)
        return f"limits: {why}" if why else ""

    def _fall_back(self, observation, target, report, info, reason, plan=None, x0=None,
                   l_exec=None, lead=math.nan) -> Decision:
        """This cycle's decision when its solve cannot be used (``reason``): the previous plan's
        move for this cycle (``fallback: plan``, re-checked against the limits at the measured
        state), else the switching controller's decision. ``fallback_to`` in the log says
        which, ``plan_rejected`` why not the plan."""
        self.fallbacks_ += 1
        info["fallback_reason"] = reason
        if x0 is not None:
            move, why = self._plan_move(plan, x0, l_exec)
            if move is not None:
                self.plan_fallbacks_ += 1
                info.update(fallback_to="plan", plan_age=int(plan["age"]), plan_rejected="")
                command = self._command(move, info, lead, l_exec)
                self._remember(command, report)
                return Decision(command, "fallback-plan", None, info)
            info["plan_rejected"] = why
        info["fallback_to"] = "switching"
        if self._plan is plan:
            self._plan = None          # no valid plan now; a late solve's plan stays the next one
        decision = self.fallback.step(observation, target, report)
        c = decision.command
        info.update(move_insert_mm=1e3 * c.insert_m, move_tendon_mm=1e3 * c.tendon_m)
        if c.mode == "grow":
            self._last = (catheter_lead(observation), self._exec_length(report))
        self._remember(c, report)
        return Decision(c, f"fallback-{decision.mode}", decision.predicted_tip,
                        {**decision.info, **info})


def _mpc_factory(request):
    from .registry import default_controller_file
    path = request.config or default_controller_file("mpc.yaml")
    settings = load_mpc_settings(path, request.name)
    name = request.model_name or settings.model
    if request.model_file is not None:
        model = ControlModel.from_params_file(request.model_file, name)
    else:
        model = ControlModel.fit_dataset(name)
    return MpcController(model, settings, name=request.name)


def _register() -> None:
    from .registry import controller_names, register_controller
    for name, summary in (("mpc", "MPC solved every cycle on the identified model (real-time "
                                  "iteration; controllers/mpc.yaml)"),
                          ("mpc-sqp", "the MPC solved to convergence by sqpmethod + qrqp"),
                          ("mpc-ipopt", "the MPC solved to convergence by ipopt")):
        if name not in controller_names():
            register_controller(name, _mpc_factory, summary)


_register()
