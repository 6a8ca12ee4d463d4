"""The control loop: observe, decide, apply, log; one row per duty cycle in ``cycles.csv``.

::

    from mammobot_oc.rig import load_rig
    from mammobot_oc.control import make_controller, run, Reference

    with load_rig("sim", seed=0) as rig:
        result = run(rig, make_controller("switching"), Reference.targets([[0.01, 0.06]]),
                     log="out/cycles.csv")
    print(result.table())

Per target: ``home()`` (when the reference says so, as the paper starts every target from the
retracted robot), ``controller.reset(report, limits)``, then cycles of

1. ``observation = rig.observer.observe()`` and ``truth = rig.truth()`` (the rig's clock);
2. the stop rules (:class:`StopRules`) on that observation: passed (a path's waypoint, see
   :attr:`Reference.pass_tolerance`), converged (tip error below
   ``tolerance`` for ``dwell`` consecutive observations), settled (the controller held for
   ``dwell`` cycles without converging), maximum cycles, rig-clock and wall deadlines, no progress
   (the best error has not improved by ``progress_min`` in ``no_progress_cycles``), saturation
   (``max_saturated`` cycles in a row at an actuator limit: flagged by the executor or held by
   the controller in mode ``saturated``), a streak of invalid observations, the catheter-sheath distance past ``max_sheath_catheter``, the executor
   not ready;
3. ``decision = controller.step(observation, target, report)``; ``report =
   executor.apply(decision.command)``;
4. one row written and flushed (:data:`COLUMNS`).

Any exception or Ctrl-C ends in ``executor.safe_stop(reason)``; the reason is the last row of the
log (mode ``stopped``), every row before it is on disk, and the exception propagates (the CLI turns
Ctrl-C into exit status 130).

Wall-clock durations are the only columns that differ between two runs with the same seed on a
simulated rig; they end in ``_wall_ms`` (:data:`WALL_COLUMNS`).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import sys
import time
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from ..params import ParamSet, param
from .base import HOLD_MODES, ControlError, Decision, Target
from .model import catheter_lead

__all__ = ["StopRules", "Reference", "TargetOutcome", "RunResult", "CycleLog", "run",
           "COLUMNS", "WALL_COLUMNS", "Progress", "REACHED"]

#: Stop reasons of a target that was reached: converged onto, or a waypoint passed.
REACHED = ("converged", "passed")


@dataclasses.dataclass(frozen=True)
class StopRules(ParamSet):
    """When one target's run ends (values with units in YAML)."""

    kind = "stop rules"

    tolerance: float = param(0.5e-3, "m", "converged: tip error below this", bounds=(0.0, 0.1),
                             open_lower=True, edge_unit="mm")
    dwell: int = param(3, "1", "... for this many consecutive observations", bounds=(1, 1000))
    max_cycles: int = param(300, "1", "cycles per target at most", bounds=(1, 100000))
    max_rig_s: float = param(3600.0, "s", "rig-clock time per target at most",
                             bounds=(0.0, 1e7), open_lower=True)
    max_wall_s: float = param(3600.0, "s", "wall-clock time per target at most",
                              bounds=(0.0, 1e7), open_lower=True)
    no_progress_cycles: int = param(60, "1", "stop when the best error has not improved ...",
                                    bounds=(1, 100000))
    progress_min: float = param(0.05e-3, "m", "... by this much in that many cycles",
                                bounds=(0.0, 0.1), edge_unit="mm")
    max_invalid: int = param(10, "1", "stop after this many invalid observations in a row",
                             bounds=(1, 100000))
    max_saturated: int = param(5, "1", "stop after this many cycles in a row at an actuator limit",
                               bounds=(1, 100000))
    max_sheath_catheter: float = param(20e-3, "m", "stop when the tips are further apart",
                                       bounds=(0.0, 1.0), open_lower=True, edge_unit="mm")


@dataclasses.dataclass(frozen=True, eq=False)
class Reference:
    """Target points (N, 3) m and how to visit them.

    ``home_each``: start every target from the retracted robot (target positioning); else go on
    from where the previous target left the robot (a trajectory).
    ``preview``: how many following points of the same path a :class:`Target` carries.
    ``groups``: optional label per point (e.g. a phantom branch); ``home`` before each new group
    unless ``home_groups`` is False (the reference then goes back on its own points, e.g. a
    retraction to a bifurcation).
    ``pass_tolerance``: optional per point, m: ``0`` for a target that must converge under the
    stop rules, ``> 0`` for a waypoint of a path, passed (stop reason ``passed``) as soon as one
    valid observation puts the tip within that planar distance of it.
    ``path``: a trajectory (``home_each`` False) is *followed as a path* by a controller that
    declares ``follows_paths = True`` (the MPC): it is reset once per path, not per point, sees the
    points ahead in ``Target.preview``, and a point between the path's first and last is passed
    without a stop or a dwell (stop reason ``passed``, see :func:`run`). A controller without
    ``follows_paths`` (the switching controller) runs the same points as a series of target steps,
    as the paper does. Either way every point gets one :class:`TargetOutcome`, so the metrics of
    Tables III-IV are computed the same way (see :func:`run`).
    """

    points: np.ndarray
    home_each: bool = True
    preview: int = 0
    groups: tuple[str, ...] | None = None
    home_groups: bool = True
    pass_tolerance: tuple[float, ...] | None = None
    path: bool = True

    def __post_init__(self):
        p = np.asarray(self.points, float)
        if p.ndim == 2 and p.shape[1] == 2:
            p = np.column_stack([p, np.zeros(len(p))])
        if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0 or not np.all(np.isfinite(p)):
            raise ControlError(f"Reference.points must be a finite non-empty (N, 2) or (N, 3) "
                               f"array in m, got shape {np.shape(self.points)}")
        object.__setattr__(self, "points", p)
        if self.groups is not None and len(self.groups) != len(p):
            raise ControlError(f"Reference.groups has {len(self.groups)} labels for {len(p)} "
                               f"points")
        if self.pass_tolerance is not None:
            tol = tuple(float(t) for t in self.pass_tolerance)
            if len(tol) != len(p) or not all(math.isfinite(t) and t >= 0.0 for t in tol):
                raise ControlError(f"Reference.pass_tolerance must give one finite value >= 0 m "
                                   f"per point ({len(p)}), got {self.pass_tolerance!r}")
            object.__setattr__(self, "pass_tolerance", tol)

    @classmethod
    def targets(cls, points, **kw) -> "Reference":
        return cls(points, home_each=True, **kw)

    @classmethod
    def trajectory(cls, points, preview: int = 10, **kw) -> "Reference":
        return cls(points, home_each=False, preview=preview, **kw)

    def __len__(self) -> int:
        return len(self.points)

    def target(self, i: int) -> Target:
        preview = None
        if self.preview and not self.home_each:
            end = i + 1
            while end < min(len(self.points), i + 1 + self.preview) and not self.starts_from_home(end):
                end += 1
            preview = self.points[i + 1:end] if end > i + 1 else None
        elif self.preview:
            preview = self.points[i + 1:i + 1 + self.preview]
            preview = preview if len(preview) else None
        return Target(self.points[i], preview, i)

    def starts_from_home(self, i: int) -> bool:
        if i == 0 or self.home_each:
            return True
        return (self.home_groups and self.groups is not None
                and self.groups[i] != self.groups[i - 1])

    def passing(self, i: int) -> float:
        """The waypoint tolerance of point ``i`` (m; 0: a target that must converge)."""
        return 0.0 if self.pass_tolerance is None else self.pass_tolerance[i]

    def subset(self, n: int) -> "Reference":
        """The first ``n`` points (quick looks), with their labels and tolerances."""
        return dataclasses.replace(
            self, points=self.points[:n],
            groups=None if self.groups is None else self.groups[:n],
            pass_tolerance=None if self.pass_tolerance is None else self.pass_tolerance[:n])

    def ends_path(self, i: int) -> bool:
        """Point ``i`` is the last of its path (the reference's last, or the next starts from home)."""
        return i == len(self.points) - 1 or self.starts_from_home(i + 1)

    def followed_as_path(self, controller) -> bool:
        """Whether ``controller`` follows this reference as a path (see the class docstring)."""
        return (self.path and not self.home_each
                and bool(getattr(controller, "follows_paths", False)))


@dataclasses.dataclass(frozen=True)
class TargetOutcome:
    """How one target's run ended. Errors in m; ``truth_error`` NaN without ground truth."""

    index: int
    target: tuple[float, float, float]
    converged: bool
    reason: str
    cycles: int
    error: float
    truth_error: float
    arc_length: float
    truth_arc_length: float
    t_start: float
    t_end: float


@dataclasses.dataclass(frozen=True, eq=False)
class RunResult:
    """All targets of one run, the log's path, and why it ended."""

    controller: str
    outcomes: tuple[TargetOutcome, ...]
    log_path: Path | None
    stopped: str = ""            # "" when every target ran; else the reason of a safe stop

    @property
    def n_converged(self) -> int:
        return sum(o.converged for o in self.outcomes)

    @property
    def cycles(self) -> int:
        return sum(o.cycles for o in self.outcomes)

    def table(self) -> str:
        lines = [f"{self.controller}: {self.n_converged}/{len(self.outcomes)} converged, "
                 f"{self.cycles} cycles" + (f"; stopped: {self.stopped}" if self.stopped else ""),
                 "  #   x_mm   y_mm  conv  cycles  err_mm  truth_mm  reason"]
        for o in self.outcomes:
            lines.append(f"{o.index:3d} {o.target[0] * 1e3:6.1f} {o.target[1] * 1e3:6.1f}  "
                         f"{'yes' if o.converged else 'no ':4s} {o.cycles:6d}  "
                         f"{o.error * 1e3:6.3f}  {o.truth_error * 1e3:8.3f}  {o.reason}")
        return "\n".join(lines)


# ----------------------------------------------------------------------- the log
_BASE = ["cycle", "target", "target_cycle", "t_obs_s", "t_report_s", "mode", "controller_mode",
         "target_x_mm", "target_y_mm", "target_z_mm",
         "obs_valid", "obs_reason", "obs_catheter_x_mm", "obs_catheter_y_mm", "obs_catheter_z_mm",
         "obs_sheath_valid", "obs_sheath_x_mm", "obs_sheath_y_mm", "obs_sheath_z_mm",
         "obs_lead_mm", "obs_tip_distance_mm", "error_mm",
         "cmd_mode", "cmd_insert_mm", "cmd_tendon_mm", "cmd_roll_deg",
         "exec_insert_mm", "exec_tendon_mm", "exec_roll_deg", "saturated",
         "insert_travel_mm", "tendon_travel_mm", "channel_travel_mm", "catheter_length_mm",
         "pressure_kpa_abs", "vented", "executor_state",
         "pred_x_mm", "pred_y_mm",
         "truth_catheter_x_mm", "truth_catheter_y_mm", "truth_catheter_z_mm",
         "truth_sheath_x_mm", "truth_sheath_y_mm", "truth_sheath_z_mm",
         "truth_catheter_length_mm", "truth_sheath_length_mm", "truth_error_mm",
         "stop_reason"]
#: Wall-clock durations per stage (differ between runs).
WALL_COLUMNS = ["observe_wall_ms", "decide_wall_ms", "apply_wall_ms"]
COLUMNS = _BASE + WALL_COLUMNS


def _fmt(value) -> str:
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return "" if math.isnan(v) else f"{v:.6g}"
    return str(value)


class CycleLog:
    """``cycles.csv`` written row by row and flushed (never held in memory)."""

    def __init__(self, path: str | Path | None, extra: Sequence[str] = ()):
        self.path = None if path is None else Path(path)
        self.columns = COLUMNS[:len(_BASE)] + [f"info_{k}" for k in extra] + WALL_COLUMNS
        self.extra = tuple(extra)
        self.rows = 0
        self._file = None
        self._writer = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "w", newline="")
            self._writer = csv.writer(self._file, lineterminator="\n")
            self._writer.writerow(self.columns)
            self._file.flush()

    def write(self, row: dict) -> None:
        self.rows += 1
        if self._writer is None:
            return
        self._writer.writerow([_fmt(row.get(c)) for c in self.columns])
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ----------------------------------------------------------------------- progress
class Progress:
    """A one-line progress bar on a terminal (plain lines per target elsewhere)."""

    def __init__(self, total: int, stream=None, enabled: bool = True):
        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def cycle(self, target: int, cycle: int, mode: str, error_m: float) -> None:
        if not (self.enabled and self.tty):
            return
        done = int(20 * target / max(self.total, 1))
        bar = "#" * done + "-" * (20 - done)
        err = f"{error_m * 1e3:7.2f} mm" if math.isfinite(error_m) else "    n/a   "
        self.stream.write(f"\r[{bar}] target {target + 1}/{self.total} cycle {cycle:4d} "
                          f"{mode:12s} error {err}")
        self.stream.flush()

    def target_done(self, outcome: TargetOutcome) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + " " * 78 + "\r")
        self.stream.write(f"target {outcome.index + 1}/{self.total}: "
                          f"{outcome.reason} after "
                          f"{outcome.cycles} cycles, error {outcome.error * 1e3:.3f} mm\n")
        self.stream.flush()


# ----------------------------------------------------------------------- helpers
def _xyz_mm(prefix: str, v) -> dict:
    if v is None:
        return {}
    v = np.asarray(v, float).reshape(-1)
    return {f"{prefix}_{a}_mm": float(x) * 1e3 for a, x in zip("xyz", v)}


def _report_row(report) -> dict:
    if report is None:
        return {}
    row = {"t_report_s": report.t, "insert_travel_mm": report.insert_travel_m * 1e3,
           "tendon_travel_mm": report.tendon_travel_m * 1e3,
           "channel_travel_mm": report.channel_travel_m * 1e3,
           "catheter_length_mm": report.catheter_length_m * 1e3,
           "pressure_kpa_abs": report.pressure_abs / 1e3,
           "vented": getattr(report, "vented", None), "executor_state": report.state,
           "saturated": "|".join(report.saturated)}
    ex = report.executed
    if ex is not None:
        row.update(exec_insert_mm=ex.insert_m * 1e3, exec_tendon_mm=ex.tendon_m * 1e3,
                   exec_roll_deg=math.degrees(ex.roll_rad))
    return row


def _truth_row(truth, target: Target) -> dict:
    if truth is None:
        return {}
    row = _xyz_mm("truth_catheter", truth.catheter_tip)
    row.update(_xyz_mm("truth_sheath", truth.sheath_tip))
    row["truth_catheter_length_mm"] = truth.catheter_length_m * 1e3
    row["truth_sheath_length_mm"] = truth.sheath_length_m * 1e3
    row["truth_error_mm"] = _planar_error(truth.catheter_tip, target) * 1e3
    return row


def _planar_error(tip, target: Target) -> float:
    """Tip-to-target distance in the bending plane (x, y), as the paper's 2-D control (II-F)."""
    tip = np.asarray(tip, float)
    if not np.all(np.isfinite(tip[:2])):
        return float("nan")
    return float(np.hypot(*(tip[:2] - target.position[:2])))


def _arc_length(tip) -> float:
    from .model import cc_config
    tip = np.asarray(tip, float)
    if not np.all(np.isfinite(tip[:2])):
        return float("nan")
    return cc_config(float(tip[0]), float(tip[1]))[0]


# ----------------------------------------------------------------------- the loop
def run(rig, controller, reference: Reference, *, log: str | Path | CycleLog | None = None,
        rules: StopRules | None = None, progress: Progress | bool = False,
        wall_clock: Callable[[], float] = time.monotonic,
        on_cycle: Callable[[dict], None] | None = None) -> RunResult:
    """Drive ``controller`` on ``rig`` through ``reference``; return a :class:`RunResult`.

    ``log``: a path for ``cycles.csv`` (or an open :class:`CycleLog`; None: no file).
    ``on_cycle``: called with every row (the same mapping that is written).

    A trajectory followed as a path (:meth:`Reference.followed_as_path`): the controller is reset
    at the start of each path only. The path's first point (reached from the retracted robot) and
    its last end as a target step does (``dwell`` observations within ``rules.tolerance``); a
    point in between is *passed* at the first observation within the tolerance that is at or
    beyond the point along the path (the projection of the tip minus the point on the direction
    from the previous point is >= 0; within the tolerance for ``dwell`` observations passes it
    too), and the next cycle already aims at the next point: no stop, no dwell. Every other stop
    rule applies per point as in a target step. Each point's outcome (its error, in the
    registered frame and in truth) is the tip's error at the observation that passed it, the
    same quantity as a target step's final error, so the MAE of a path run is the mean over the
    reference points of the error at passing them, comparable with the target steps' MAE of
    Tables III-IV; ``cycles`` and the rig time are those of the whole path.
    """
    if not isinstance(reference, Reference):
        raise ControlError(f"run: reference must be a Reference, got {type(reference).__name__}")
    rules = StopRules() if rules is None else rules
    extra = tuple(getattr(controller, "log_fields", ()))
    own_log = not isinstance(log, CycleLog)
    cycle_log = CycleLog(log, extra) if own_log else log
    if isinstance(progress, bool):
        progress = Progress(len(reference), enabled=progress)
    executor = rig.executor
    outcomes: list[TargetOutcome] = []
    state = {"cycle": 0, "row": None}
    try:
        report = executor.read()
        as_path = reference.followed_as_path(controller)
        for i in range(len(reference)):
            target = reference.target(i)
            home = reference.starts_from_home(i)
            if home:
                report = executor.home()
            if home or not as_path:
                controller.reset(report, executor.limits)
            tangent = None
            # a point the reference says must converge (pass_tolerance 0 where tolerances are
            # given, e.g. a phantom branch's end) is not passed on the way
            must_converge = reference.pass_tolerance is not None and reference.passing(i) == 0.0
            if as_path and not home and not reference.ends_path(i) and not must_converge:
                step = reference.points[i, :2] - reference.points[i - 1, :2]
                norm = float(np.hypot(*step))
                tangent = step / norm if norm > 0 else np.zeros(2)
            outcome, report = _run_target(rig, controller, target, report, rules, cycle_log,
                                          progress, wall_clock, on_cycle, state, extra,
                                          passing=reference.passing(i), tangent=tangent)
            outcomes.append(outcome)
            progress.target_done(outcome)
            if outcome.reason in ("executor not ready",):
                break
    except BaseException as exc:   # Ctrl-C included: stop safely, log why, keep every row
        # a Ctrl-C inside compiled code (CasADi) may surface as another error (SystemError: "...
        # returned a result with an exception set") with the KeyboardInterrupt as its context
        interrupted = _is_interrupt(exc)
        reason = ("interrupted (Ctrl-C)" if interrupted else f"{type(exc).__name__}: {exc}")
        row = {"cycle": state["cycle"], "mode": "stopped", "stop_reason": reason}
        try:
            executor.safe_stop(reason)
            row.update(_report_row(executor.read()))   # the state it stopped in: vented?
        except Exception as stop_exc:                  # noqa: BLE001 - keep the first error
            row["stop_reason"] = f"{reason}; safe stop: {type(stop_exc).__name__}: {stop_exc}"
        finally:
            cycle_log.write(row)
            if own_log:
                cycle_log.close()
        if interrupted and not isinstance(exc, KeyboardInterrupt):
            raise KeyboardInterrupt(reason) from exc
        raise
    if own_log:
        cycle_log.close()
    return RunResult(getattr(controller, "name", type(controller).__name__), tuple(outcomes),
                     cycle_log.path)


def _is_interrupt(exc: BaseException) -> bool:
    """A KeyboardInterrupt, or an error raised while one was propagating (compiled code)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _run_target(rig, controller, target, report, rules, cycle_log, progress, wall_clock,
                on_cycle, state, extra, passing=0.0, tangent=None):
    executor = rig.executor
    t_start = rig.clock.now()
    wall_start = wall_clock()
    within = invalid = held = saturated = 0
    saturated_axes = ""
    best, best_cycle = math.inf, 0
    n = 0
    error = truth_error = arc = truth_arc = math.nan
    while True:
        w0 = time.perf_counter()
        obs = rig.observer.observe()
        truth = rig.truth()
        w1 = time.perf_counter()
        error = _planar_error(obs.catheter_tip, target) if obs.valid else math.nan
        if obs.valid:
            arc = _arc_length(obs.catheter_tip)
        truth_error = _planar_error(truth.catheter_tip, target) if truth is not None else math.nan
        truth_arc = truth.catheter_length_m if truth is not None else math.nan
        within = within + 1 if (obs.valid and error < rules.tolerance) else 0
        invalid = 0 if obs.valid else invalid + 1
        if obs.valid and error < best - rules.progress_min:
            best, best_cycle = error, n
        distance = obs.tip_distance_m
        lead = catheter_lead(obs)

        reason = ""
        passed = False
        if tangent is not None and within >= 1:
            # a path's point is passed once the tip is within the tolerance and at or beyond it
            # along the path (within the tolerance for the dwell, it converged anyway)
            along = float(np.dot(np.asarray(obs.catheter_tip, float)[:2] - target.position[:2],
                                 tangent))
            passed = along >= 0.0
        if passing > 0.0 and obs.valid and error < passing:
            reason = "passed"        # a path's waypoint: passed, not converged onto
        elif passed:
            reason = "passed"        # a point of a path followed as a path
        elif within >= rules.dwell:
            reason = "converged"
        elif getattr(executor, "state", "ready") in ("faulted", "closed"):
            # "holding" (the watchdog stopped the servos while the loop observed) is not a stop:
            # the next command resumes
            reason = "executor not ready"
        elif held >= rules.dwell:
            reason = "settled"
        elif n >= rules.max_cycles:
            reason = "max cycles"
        elif rig.clock.now() - t_start > rules.max_rig_s:
            reason = "rig deadline"
        elif wall_clock() - wall_start > rules.max_wall_s:
            reason = "wall deadline"
        elif n - best_cycle >= rules.no_progress_cycles:
            reason = "no progress"
        elif saturated >= rules.max_saturated:
            reason = f"saturated ({saturated_axes})"
        elif invalid >= rules.max_invalid:
            reason = "invalid observations"
        elif math.isfinite(distance) and distance > rules.max_sheath_catheter:
            reason = "sheath-catheter distance"

        row = {"cycle": state["cycle"], "target": target.index, "target_cycle": n,
               "t_obs_s": obs.t, "obs_valid": obs.valid, "obs_reason": obs.reason,
               "obs_sheath_valid": obs.sheath_valid, "obs_lead_mm": lead * 1e3,
               "obs_tip_distance_mm": distance * 1e3, "error_mm": error * 1e3,
               "observe_wall_ms": (w1 - w0) * 1e3}
        row.update(_xyz_mm("target", target.position))
        row.update({k: v for k, v in _xyz_mm("obs_catheter", obs.catheter_tip).items()})
        row.update({k: v for k, v in _xyz_mm("obs_sheath", obs.sheath_tip).items()})
        row.update(_truth_row(truth, target))
        if reason:
            row.update(_report_row(report))
            row.update(mode="end", stop_reason=reason, t_report_s=report.t if report else None)
            cycle_log.write(row)
            if on_cycle is not None:
                on_cycle(row)
            break

        w2 = time.perf_counter()
        decision = controller.step(obs, target, report)
        if not isinstance(decision, Decision):
            raise ControlError(f"{controller.name}: step() returned {type(decision).__name__}, "
                               f"not a Decision")
        w3 = time.perf_counter()
        report = executor.apply(decision.command)
        w4 = time.perf_counter()
        if decision.mode == "blind-grow":
            invalid = 0          # an unseen tip that is being grown out is not a lost tip
        held = held + 1 if (decision.mode in HOLD_MODES + ("settled",) and decision.is_hold
                            and decision.mode != "no-feedback") else 0
        at_limit = tuple(report.saturated) or ((decision.info.get("saturated") or "",)
                                               if decision.mode == "saturated" else ())
        saturated = saturated + 1 if at_limit else 0
        saturated_axes = "|".join(a for a in at_limit if a) if at_limit else saturated_axes
        c = decision.command
        row.update(_report_row(report))
        row.update(mode=decision.mode, controller_mode=decision.mode, cmd_mode=c.mode,
                   cmd_insert_mm=c.insert_m * 1e3, cmd_tendon_mm=c.tendon_m * 1e3,
                   cmd_roll_deg=math.degrees(c.roll_rad), decide_wall_ms=(w3 - w2) * 1e3,
                   apply_wall_ms=(w4 - w3) * 1e3)
        if decision.predicted_tip is not None:
            row.update(pred_x_mm=decision.predicted_tip[0] * 1e3,
                       pred_y_mm=decision.predicted_tip[1] * 1e3)
        for k in extra:
            v = decision.info.get(k)
            row[f"info_{k}"] = v
        cycle_log.write(row)
        if on_cycle is not None:
            on_cycle(row)
        progress.cycle(target.index, n, decision.mode, error)
        n += 1
        state["cycle"] += 1
    outcome = TargetOutcome(target.index, tuple(float(v) for v in target.position),
                            reason in REACHED, reason, n, error, truth_error, arc, truth_arc,
                            t_start, rig.clock.now())
    return outcome, report
