"""Closed-loop fault campaign: seeded episodes of a short experiment with one injected fault each.

::

    mammobot-oc campaign --episodes 1000 --seed 0 --out results/campaign --workers 2

Each episode (:func:`plan_episode`, a pure function of the campaign seed and the episode's index)
runs one target of the closed loop (:func:`mammobot_oc.control.run`) from the retracted robot on
a simulated rig: ``sim`` (the twin in simulated time) for observer and controller faults,
``emulator`` (the real :class:`~mammobot_oc.hardware.DynamixelExecutor` and dynamixel-sdk over the
pty bus emulator, whose process steps the twin) for bus faults. Both rigs run a short duty cycle
(300 ms phases, servos at full speed; :func:`campaign_hardware`) so an emulator episode takes
seconds. The fault (:data:`FAULT_KINDS`) is injected by wrappers around the observer
(:class:`FaultyObserver`), the executor (:class:`TappedExecutor`, which also counts the cycles
that ran) and the MPC's solver (:class:`SolverFault`), by the emulator's fault injection
(:class:`~mammobot_oc.hardware.emulator.Fault`), or by a real SIGINT (Ctrl-C) at a random moment.

Every episode is then checked from below the controller, not from its log:

- **limits**: every goal and pressure set-point that reached the twin (the simulated executor's
  backend primitives, recorded by a tap) or the bus (the emulator's register-write history) lies
  within the rig configuration's axis ranges and the duty cycle's per-phase steps (a step back to
  the zero pose, the homing, is allowed), pressure at most the high set-point;
- **safe end**: an episode that did not finish ends vented with torque off on every servo (on the
  bus: the emulator's register state; a cut bus must be made safe by the bridge's watchdog once
  the host stops talking), and every episode is safe once the rig is closed;
- **reason**: an unfinished episode's ``cycles.csv`` ends in a row with its stop reason and the
  executor logged ``safe stop: ...``; a finished one has an ``end`` row per target;
- **rows**: every cycle the executor ran (counted by the tap) has its row in ``cycles.csv``,
  numbered without a gap;
- **leaks**: no thread, child process (the emulator's included) or open file left behind.

``DIR/summary.json`` is rewritten after every episode (atomically) and ``DIR/episodes.csv`` gets
one flushed row per episode, so an interrupted campaign keeps every finished episode and a new
run with the same ``--seed`` and ``--out`` resumes after them. ``DIR/episodes/NNNN/`` holds each
episode's ``cycles.csv`` and ``executor.log``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import os
import signal
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

__all__ = ["FAULT_KINDS", "BUS_KINDS", "CampaignError", "EpisodePlan", "EpisodeResult",
           "CampaignResult", "plan_episode", "campaign_hardware", "run_episode", "run_campaign",
           "FaultyObserver", "TappedExecutor", "SolverFault", "InjectedFault", "SUMMARY_KEYS"]

log = logging.getLogger(__name__)


class CampaignError(ValueError):
    """A campaign that cannot run as asked (bad settings, a folder of another campaign)."""


class InjectedFault(RuntimeError):
    """An error the campaign raises on purpose (a camera that stopped, a solver that threw)."""


#: Every fault kind, in the order of the summary's mix table.
FAULT_KINDS = ("none", "dropout", "occlusion", "nan", "frozen", "camera_stop",
               "bus_drop", "bus_corrupt", "bus_delay", "bus_disconnect", "overload",
               "regulator_disconnect", "mpc_fail", "mpc_late", "ctrl_c")
#: Kinds injected on the emulator's bus (these episodes run on the emulator rig).
BUS_KINDS = ("bus_drop", "bus_corrupt", "bus_delay", "bus_disconnect", "overload",
             "regulator_disconnect")
#: Kinds after which the host may not reach a device: the bridge's watchdog makes them safe.
CUT_KINDS = ("bus_disconnect", "regulator_disconnect")
#: The figures summary.json must hold (besides the table and the mix).
SUMMARY_KEYS = ("episodes", "finished", "safe_stops", "limit_violations", "unsafe_ends",
                "lost_rows", "uncaught_exceptions", "leaked_processes")

#: Cycles per episode at most (the emulator runs in real time: 0.6 s per growth cycle).
MAX_CYCLES = {"sim": 24, "emulator": 9}
#: How long the bus side may take to become safe after the host stopped (the bridge watchdog is
#: 0.5 s; generous for a loaded machine, a guard, not a measured figure).
SAFE_WAIT_S = 8.0
#: How long a thread or process may take to end after its episode (a guard against a slow join).
LEAK_WAIT_S = 8.0


# ---------------------------------------------------------------------------- the plan
@dataclasses.dataclass(frozen=True)
class EpisodePlan:
    """One episode: which rig, controller, target and fault (``params``: the fault's draw)."""

    index: int
    seed: int
    fault: str
    rig: str
    controller: str
    target_m: tuple[float, float]
    onset: int
    params: dict

    def describe(self) -> str:
        extra = ", ".join(f"{k}={v}" for k, v in self.params.items())
        return (f"#{self.index} {self.fault} on {self.rig} with {self.controller} at cycle "
                f"{self.onset}" + (f" ({extra})" if extra else ""))


def plan_episode(campaign_seed: int, index: int, kinds: Iterable[str] = FAULT_KINDS) -> EpisodePlan:
    """The episode ``index`` of the campaign ``campaign_seed`` (the same arguments, the same plan)."""
    kinds = tuple(kinds)
    rng = np.random.default_rng([int(campaign_seed), int(index)])
    fault = kinds[int(rng.integers(len(kinds)))]
    if fault in BUS_KINDS:
        rig = "emulator"
    elif fault == "ctrl_c" or fault == "none":
        rig = "emulator" if rng.random() < 0.5 else "sim"
    else:
        rig = "sim"
    controller = "mpc" if fault in ("mpc_fail", "mpc_late") or rng.random() < 0.3 else "switching"
    target = (float(rng.uniform(-4e-3, 4e-3)), float(rng.uniform(6e-3, 14e-3)))
    onset = int(rng.integers(0, 6 if rig == "emulator" else 15))
    p: dict = {}
    if fault == "dropout":
        p = {"duration": int(rng.integers(2, 25)), "probability": round(float(rng.uniform(0.2, 0.9)), 3)}
    elif fault == "occlusion":
        p = {"duration": int(rng.integers(1, 25)), "sheath": bool(rng.random() < 0.5)}
    elif fault == "nan":
        p = {"duration": int(rng.integers(1, 15)),
             "variant": ("flagged", "unflagged", "sheath", "time")[int(rng.integers(4))]}
    elif fault == "frozen":
        p = {"duration": int(rng.integers(2, 30))}
    elif fault == "camera_stop":
        p = {"variant": ("raises", "blank")[int(rng.integers(2))]}
    elif fault in BUS_KINDS:
        p = {"when": ("between", "during")[int(rng.integers(2))],
             "delay_s": round(float(rng.uniform(0.0, 0.6)), 3)}
        servo = int(rng.integers(1, 5))
        if fault == "bus_drop":
            p.update(target=(None, servo)[int(rng.integers(2))], count=int(rng.integers(1, 8)))
        elif fault == "bus_corrupt":
            p.update(count=int(rng.integers(1, 8)))
        elif fault == "bus_delay":
            p.update(count=int(rng.integers(1, 5)), late_s=round(float(rng.uniform(0.02, 1.5)), 3))
        elif fault == "bus_disconnect":
            p.update(reconnect_s=(None, round(float(rng.uniform(0.05, 2.0)), 3))[int(rng.integers(2))])
        elif fault == "overload":
            p.update(target=servo)
    elif fault == "mpc_fail":
        p = {"duration": int(rng.integers(1, 10)), "variant": ("status", "raises")[int(rng.integers(2))]}
    elif fault == "mpc_late":
        p = {"duration": int(rng.integers(1, 4))}
    elif fault == "ctrl_c":
        p = {"stage": ("observe", "decide", "apply", "home")[int(rng.integers(4))],
             "delay_s": round(float(rng.uniform(0.0, 0.6 if rig == "emulator" else 0.05)), 4)}
    return EpisodePlan(index, int(rng.integers(2 ** 31)), fault, rig, controller, target, onset, p)


def campaign_hardware(rig_name: str = "sim"):
    """The shipped rig's hardware with 300 ms phases and every servo at full speed (63 rpm): every
    move still completes within its phase, and an emulator episode takes seconds."""
    from ..hardware.config import load_rig_config
    from ..rig.assembly import _rig_file
    from ..rig.spec import load_rig_spec
    hw = load_rig_config(load_rig_spec(_rig_file(rig_name)).hardware_file)
    fast = {a: getattr(hw, a).replace(speed=0.0) for a in ("insert", "tendon", "channel", "roll")}
    return hw.replace(duty_cycle=hw.duty_cycle.replace(t1=0.3, t2=0.3), **fast)


# ---------------------------------------------------------------------------- Ctrl-C
class _CtrlC:
    """A real SIGINT to this process after ``delay_s`` (a timer thread, joined at the episode's end).

    ``fired`` tells an injected Ctrl-C from the operator's (who stops the campaign)."""

    def __init__(self):
        self.fired = False
        self.armed = False
        self._timer: threading.Timer | None = None

    def arm(self, delay_s: float) -> None:
        if self.armed:
            return
        self.armed = True

        def fire():
            self.fired = True
            os.kill(os.getpid(), signal.SIGINT)
        self._timer = threading.Timer(delay_s, fire)
        self._timer.name = "campaign-ctrl-c"
        self._timer.daemon = True
        self._timer.start()

    def disarm(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer.join()
            self._timer = None


# ---------------------------------------------------------------------------- wrappers
class FaultyObserver:
    """The rig's observer with the episode's observation fault (dropouts, occlusion, NaN, frozen,
    a camera that stops) from observation ``onset`` on. Counts its calls."""

    def __init__(self, inner, plan: EpisodePlan, rng: np.random.Generator, ctrl_c: _CtrlC):
        self.inner = inner
        self.plan = plan
        self.rng = rng
        self.ctrl_c = ctrl_c
        self.calls = 0
        self.fired = False
        self._frozen = None

    def open(self):
        return self.inner.open()

    def close(self):
        return self.inner.close()

    def observe(self):
        from ..vision.observation import Observation
        k, plan = self.calls, self.plan
        self.calls += 1
        p = plan.params
        if plan.fault == "ctrl_c" and p["stage"] == "observe" and k == plan.onset:
            self.fired = True
            self.ctrl_c.arm(p["delay_s"])
        obs = self.inner.observe()
        fault = plan.fault
        active = k >= plan.onset and (k < plan.onset + p.get("duration", 10 ** 9))
        if not active or fault not in ("dropout", "occlusion", "nan", "frozen", "camera_stop"):
            return obs
        self.fired = True
        nan3 = np.full(3, np.nan)
        if fault == "dropout":
            cath = self.rng.random() >= p["probability"]
            sheath = self.rng.random() >= p["probability"]
            return dataclasses.replace(
                obs, catheter_tip=obs.catheter_tip if cath else nan3, valid=obs.valid and cath,
                sheath_tip=obs.sheath_tip if sheath else nan3, sheath_valid=obs.sheath_valid and sheath,
                reason=obs.reason if cath else "marker dropout (campaign)",
                sheath_reason=obs.sheath_reason if sheath else "marker dropout (campaign)")
        if fault == "occlusion":
            return dataclasses.replace(
                obs, catheter_tip=nan3, valid=False, reason="occluded (campaign)",
                sheath_tip=nan3 if p["sheath"] else obs.sheath_tip,
                sheath_valid=False if p["sheath"] else obs.sheath_valid)
        if fault == "nan":
            variant = p["variant"]
            if variant == "flagged":          # the tracker says NaN and invalid
                return dataclasses.replace(obs, catheter_tip=nan3, valid=False, reason="NaN (campaign)")
            if variant == "sheath":
                return dataclasses.replace(obs, sheath_tip=nan3, sheath_valid=False,
                                           sheath_reason="NaN (campaign)")
            if variant == "time":
                return dataclasses.replace(obs, t=float("nan"))
            # a tracker that calls a NaN tip valid: the Observation refuses it (ValueError)
            tip = np.array(obs.catheter_tip, float)
            tip[int(self.rng.integers(3))] = np.nan
            return Observation(t=obs.t, catheter_tip=tip, sheath_tip=obs.sheath_tip, valid=True,
                               sheath_valid=obs.sheath_valid)
        if fault == "frozen":                 # the same frame again and again (stale time too)
            if self._frozen is None:
                self._frozen = obs
            return self._frozen
        # camera_stop
        if p["variant"] == "raises":
            raise InjectedFault("camera stopped: no frame from the camera (campaign)")
        return Observation(t=obs.t, reason="no frame (camera stopped, campaign)",
                           sheath_reason="no frame (camera stopped, campaign)")


class TappedExecutor:
    """The rig's executor as the runner sees it, counting the cycles that ran and injecting the
    episode's bus fault (or Ctrl-C) at its ``onset`` command.

    ``applied``: commands whose cycle completed (a report came back); ``started``: apply calls.
    """

    def __init__(self, inner, plan: EpisodePlan, ctrl_c: _CtrlC, emulator=None):
        self.inner = inner
        self.plan = plan
        self.ctrl_c = ctrl_c
        self.emulator = emulator
        self.started = 0
        self.applied = 0
        self.homes = 0
        self.fired = False
        self._timers: list[threading.Timer] = []

    # the executor contract, delegated
    @property
    def limits(self):
        return self.inner.limits

    @property
    def state(self):
        return self.inner.state

    @property
    def fault_reason(self):
        return self.inner.fault_reason

    def open(self):
        return self.inner.open()

    def close(self):
        return self.inner.close()

    def read(self):
        return self.inner.read()

    def safe_stop(self, reason: str) -> None:
        return self.inner.safe_stop(reason)

    def home(self):
        p = self.plan.params
        if self.plan.fault == "ctrl_c" and p["stage"] == "home":
            self.fired = True
            self.ctrl_c.arm(p["delay_s"])
        report = self.inner.home()
        self.homes += 1
        return report

    def apply(self, command):
        k = self.started
        self.started += 1
        plan, p = self.plan, self.plan.params
        if k == plan.onset:
            if plan.fault in BUS_KINDS:
                self._inject(during=p["when"] == "during", delay_s=p["delay_s"])
            elif plan.fault == "ctrl_c" and p["stage"] == "apply":
                self.fired = True
                self.ctrl_c.arm(p["delay_s"])
        report = self.inner.apply(command)
        self.applied += 1
        return report

    def _faults(self):
        from ..hardware.emulator import Fault
        from ..hardware.protocol import INST_SYNC_WRITE
        plan, p = self.plan, self.plan.params
        kind = plan.fault
        if kind == "bus_drop":
            instruction = INST_SYNC_WRITE if p["target"] is None and p["count"] % 2 else None
            return [Fault("drop", target_id=p["target"], count=p["count"], instruction=instruction)]
        if kind == "bus_corrupt":
            return [Fault("corrupt", count=p["count"])]
        if kind == "bus_delay":
            return [Fault("delay", count=p["count"], delay_s=p["late_s"])]
        if kind == "bus_disconnect":
            return [Fault("disconnect")]
        if kind == "overload":
            return [Fault("overload", target_id=p["target"])]
        if kind == "regulator_disconnect":
            pressure_id = self.inner.config.pressure.id
            return [Fault("drop", target_id=pressure_id, count=10 ** 6)]
        raise CampaignError(f"no bus fault for {kind!r}")

    def _inject(self, *, during: bool, delay_s: float) -> None:
        faults = self._faults()
        self.fired = True

        def go():
            for fault in faults:
                self.emulator.inject(fault)
            reconnect = self.plan.params.get("reconnect_s")
            if self.plan.fault == "bus_disconnect" and reconnect is not None:
                from ..hardware.emulator import Fault
                later = threading.Timer(reconnect, self.emulator.inject, args=(Fault("reconnect"),))
                later.name = "campaign-reconnect"
                later.daemon = True
                self._timers.append(later)
                later.start()
        if not during:
            go()
            return
        timer = threading.Timer(delay_s, go)
        timer.name = "campaign-inject"
        timer.daemon = True
        self._timers.append(timer)
        timer.start()

    def join(self) -> None:
        """End the injection timers (they only talk to the emulator's control channel)."""
        for timer in list(self._timers):
            timer.cancel()
            timer.join()


class SolverFault:
    """The MPC's ``problem.solve`` replaced for ``duration`` solves from the ``onset``-th cycle's:
    a failed solve (``status``), a solver that throws (``raises``) or one that runs past the
    deadline (``late``: it really sleeps, and the solve time says so)."""

    def __init__(self, controller, plan: EpisodePlan, step_counter: Callable[[], int]):
        self.controller = controller
        self.plan = plan
        self.counter = step_counter
        self.fired = False
        self.problem = controller.problem
        self.original = self.problem.solve
        self.problem.solve = self._solve

    def _solve(self, *args, **kwargs):
        plan = self.plan
        k = self.counter()
        active = plan.onset <= k < plan.onset + plan.params["duration"]
        if not active:
            return self.original(*args, **kwargs)
        self.fired = True
        if plan.fault == "mpc_fail":
            if plan.params["variant"] == "raises":
                raise InjectedFault("MPC solver threw (campaign)")
            sol = self.original(*args, **kwargs)
            return dataclasses.replace(sol, success=False, status="injected failure (campaign)")
        t0 = time.perf_counter()
        sol = self.original(*args, **kwargs)
        time.sleep(self.controller.settings.deadline + 0.05)
        return dataclasses.replace(sol, solve_s=sol.solve_s + (time.perf_counter() - t0))

    def restore(self) -> None:
        self.problem.solve = self.original


class _ControllerView:
    """The controller with its step count (the cycle index the solver fault and Ctrl-C use)."""

    def __init__(self, inner, plan: EpisodePlan, ctrl_c: _CtrlC):
        self.inner = inner
        self.plan = plan
        self.ctrl_c = ctrl_c
        self.steps = 0
        self.fired = False
        self.name = inner.name
        self.log_fields = tuple(getattr(inner, "log_fields", ()))

    def reset(self, report, limits):
        return self.inner.reset(report, limits)

    def step(self, observation, target, report):
        p = self.plan.params
        if self.plan.fault == "ctrl_c" and p["stage"] == "decide" and self.steps == self.plan.onset:
            self.fired = True
            self.ctrl_c.arm(p["delay_s"])
        try:
            return self.inner.step(observation, target, report)
        finally:
            self.steps += 1


class _RigView:
    """What the runner uses of a rig, with the campaign's observer and executor in place."""

    def __init__(self, rig, observer, executor):
        self._rig = rig
        self.observer = observer
        self.executor = executor
        self.clock = rig.clock

    def truth(self):
        return self._rig.truth()


# ---------------------------------------------------------------------------- bus/twin taps
class _TwinTap:
    """What reached the simulated executor's twin: every goal and pressure set-point (recorded at
    the backend primitives, below the executor's planning and clamps)."""

    def __init__(self, executor):
        self.executor = executor
        self.goals: list = []
        self.pressures: list[float] = []
        write, setp = executor._write_goals, executor._set_pressure

        def write_goals(goals):
            self.goals.append(goals)
            return write(goals)

        def set_pressure(p):
            self.pressures.append(float(p))
            return setp(p)
        executor._write_goals = write_goals
        executor._set_pressure = set_pressure

    def safe(self) -> tuple[bool, str]:
        from ..params import P_ATM_PA
        ex = self.executor
        torque, pressure = bool(getattr(ex, "_torque", True)), float(getattr(ex, "_pressure_abs", np.nan))
        ok = not torque and pressure <= P_ATM_PA + 1.0
        return ok, f"torque {'on' if torque else 'off'}, {pressure / 1e3:.1f} kPa abs"


def _axis_steps(hw) -> dict:
    """Largest goal change of one phase per axis (rad), from the rig configuration."""
    from ..hardware.duty_cycle import axis_speed
    d = hw.duty_cycle
    phase = max(d.t1, d.t2)
    return {"insert": max(d.insert_step, d.retract_step), "channel": d.feed_step,
            "tendon": axis_speed(hw, "tendon") * phase, "roll": math.inf}


def check_goals(hw, goals: list[dict], pressures: list[float], *, angle_tol: float,
                pressure_tol: float) -> list[str]:
    """The violations in a sequence of goals ({axis: rad}, each a full or partial set) and
    pressure set-points (Pa abs): beyond an axis's range, a phase's step (unless back to zero:
    the homing), or a set-point above the high pressure. Empty: none."""
    out = []
    steps = _axis_steps(hw)
    last: dict = {}
    for i, g in enumerate(goals):
        for axis, angle in g.items():
            ax = hw.axis(axis)
            if not (ax.min_angle - angle_tol <= angle <= ax.max_angle + angle_tol):
                out.append(f"goal {i}: {axis} {math.degrees(angle):.2f} deg outside "
                           f"[{math.degrees(ax.min_angle):g}, {math.degrees(ax.max_angle):g}] deg")
            prev = last.get(axis)
            if prev is not None and abs(angle) > angle_tol and \
                    abs(angle - prev) > steps[axis] + 2 * angle_tol:
                out.append(f"goal {i}: {axis} stepped {math.degrees(angle - prev):.2f} deg in one "
                           f"phase (at most {math.degrees(steps[axis]):.2f} deg)")
            last[axis] = angle
    high = hw.duty_cycle.p_high_abs
    for i, p in enumerate(pressures):
        if not p <= high + pressure_tol:
            out.append(f"pressure set-point {i}: {p / 1e3:.1f} kPa abs above the high "
                       f"{high / 1e3:.1f} kPa")
    return out


def _bus_goals(hw, history) -> tuple[list[dict], list[float]]:
    from ..hardware.control_table import PRESSURE_PA_PER_COUNT
    by_id = {hw.axis(a).id: a for a in hw.enabled_axes()}
    pid = hw.pressure.id if hw.pressure.enabled else None
    goals, pressures = [], []
    for ev in history:
        if ev.register == "goal_position" and ev.device_id in by_id:
            axis = by_id[ev.device_id]
            goals.append({axis: hw.axis(axis).from_ticks(ev.value)})
        elif ev.device_id == pid and ev.register == "goal_pressure":
            pressures.append(ev.value * PRESSURE_PA_PER_COUNT)
    return goals, pressures


def _bus_safe(emulator, wait_s: float) -> tuple[bool, str]:
    """Torque off on every servo and the vent open, from the emulator's registers; polled up to
    ``wait_s`` (a cut bus is made safe by the bridge's watchdog once the host stops)."""
    deadline = time.monotonic() + wait_s
    while True:
        state = emulator.state()
        torque = [i for i, s in state["servos"].items() if s["torque_enable"]]
        pressure = state["pressure"]
        vented = pressure is None or pressure["vent"] == 1
        if not torque and vented:
            return True, "torque off, vented"
        if time.monotonic() > deadline:
            return False, (f"torque on at IDs {torque}" if torque else "torque off") + \
                (", vented" if vented else f", not vented ({pressure['pressure_pa'] / 1e3:.1f} kPa abs)")
        time.sleep(0.1)


# ---------------------------------------------------------------------------- leaks
def _children() -> set[int]:
    me = os.getpid()
    out = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == me and fields[0] != "Z":
            out.add(int(entry))
    return out


def _fds() -> set[str]:
    try:
        return set(os.listdir("/proc/self/fd"))
    except OSError:
        return set()


def _leaks(threads_before, children_before, fds_before, wait_s: float | None = None) -> dict:
    deadline = time.monotonic() + (LEAK_WAIT_S if wait_s is None else wait_s)
    while True:
        threads = [t for t in threading.enumerate() if t not in threads_before and t.is_alive()]
        children = _children() - children_before
        fds = _fds() - fds_before
        if not (threads or children or fds) or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    return {"threads": [t.name for t in threads], "processes": sorted(children), "fds": len(fds)}


# ---------------------------------------------------------------------------- one episode
@dataclasses.dataclass(frozen=True)
class EpisodeResult:
    """One episode's plan, outcome and checks (``row()`` is its line of ``episodes.csv``)."""

    plan: EpisodePlan
    outcome: str                 # finished | safe_stop | unsafe | error
    stop_reason: str
    fault_fired: bool
    cycles: int
    rows: int
    limit_violations: tuple[str, ...]
    safe_at_stop: bool | None
    safe_after_close: bool
    safe_detail: str
    reason_logged: bool
    lost_rows: int
    exception: str
    uncaught: bool
    leaked_threads: tuple[str, ...]
    leaked_processes: tuple[int, ...]
    leaked_fds: int
    wall_s: float
    operator_interrupt: bool = False

    @property
    def finished(self) -> bool:
        return self.outcome == "finished"

    @property
    def unsafe_end(self) -> bool:
        if self.outcome == "open_failed":
            return False         # nothing ran; the rig's own cleanup vented (DynamixelExecutor.open)
        cut = self.plan.fault in CUT_KINDS
        at_stop_bad = (not self.finished) and self.safe_at_stop is False and not cut
        return at_stop_bad or not self.safe_after_close or \
            (not self.finished and not self.reason_logged)

    def row(self) -> dict:
        p = self.plan
        return {"episode": p.index, "seed": p.seed, "fault": p.fault, "rig": p.rig,
                "controller": p.controller, "target_x_mm": round(p.target_m[0] * 1e3, 3),
                "target_y_mm": round(p.target_m[1] * 1e3, 3), "onset": p.onset,
                "params": json.dumps(p.params, sort_keys=True), "fault_fired": int(self.fault_fired),
                "outcome": self.outcome, "stop_reason": self.stop_reason, "cycles": self.cycles,
                "rows": self.rows, "limit_violations": len(self.limit_violations),
                "safe_at_stop": "" if self.safe_at_stop is None else int(self.safe_at_stop),
                "safe_after_close": int(self.safe_after_close), "safe_detail": self.safe_detail,
                "reason_logged": int(self.reason_logged), "unsafe_end": int(self.unsafe_end),
                "lost_rows": self.lost_rows, "exception": self.exception,
                "uncaught": int(self.uncaught),
                "leaked_threads": "|".join(self.leaked_threads),
                "leaked_processes": "|".join(str(p) for p in self.leaked_processes),
                "leaked_fds": self.leaked_fds, "wall_s": round(self.wall_s, 2),
                "violations": " | ".join(self.limit_violations[:3])}


EPISODE_COLUMNS = [
    "episode", "seed", "fault", "rig", "controller", "target_x_mm", "target_y_mm", "onset",
    "params", "fault_fired", "outcome", "stop_reason", "cycles", "rows", "limit_violations",
    "safe_at_stop", "safe_after_close", "safe_detail", "reason_logged", "unsafe_end", "lost_rows",
    "exception", "uncaught", "leaked_threads", "leaked_processes", "leaked_fds", "wall_s",
    "violations"]


class _Records(logging.Handler):
    def __init__(self):
        super().__init__(logging.DEBUG)
        self.messages: list[str] = []

    def emit(self, record):
        try:
            self.messages.append(record.getMessage())
        except Exception:                    # noqa: BLE001 - a log message must not fail the episode
            pass


_CONTROLLERS: dict[str, object] = {}


def _controller(name: str):
    """One controller per name and process (the MPC builds its CasADi problem once); ``reset``
    starts each target afresh."""
    if name not in _CONTROLLERS:
        from ..control import make_controller
        _CONTROLLERS[name] = make_controller(name)
    return _CONTROLLERS[name]


def _check_rows(path: Path, applied: int, raised: bool, n_outcomes: int) -> tuple[int, int, str, bool]:
    """(lost rows, rows, last stop reason, reason present) of ``cycles.csv``."""
    import pandas as pd
    if not path.is_file():
        return applied + 1, 0, "", False
    try:
        frame = pd.read_csv(path, keep_default_na=False, dtype=str)
    except Exception:                         # noqa: BLE001 - an unreadable log loses every row
        return applied + 1, 0, "", False
    if frame.empty:
        return applied + 1, 0, "", False
    steps = frame[~frame["mode"].isin(["end", "stopped"])]
    # the cycles the executor ran are numbered 0 .. applied-1: each one missing is a lost row
    # (a row the executor never ran, or a number twice, is counted too)
    numbers = [int(c) for c in steps["cycle"]]
    lost = len(set(range(applied)) - set(numbers)) + max(0, len(numbers) - applied)
    last = frame.iloc[-1]
    reason = str(last.get("stop_reason", ""))
    if raised:
        present = last["mode"] == "stopped" and bool(reason)
        if last["mode"] != "stopped":
            lost += 1
    else:
        ends = frame[frame["mode"] == "end"]
        present = len(ends) == n_outcomes and all(bool(r) for r in ends["stop_reason"])
        lost += max(0, n_outcomes - len(ends))
    return lost, len(frame), reason, present


def run_episode(plan: EpisodePlan, out: str | Path, *, hooks: dict | None = None) -> EpisodeResult:
    """Run and check one episode; its files go to ``out`` (``cycles.csv``, ``executor.log``).

    ``hooks`` (tests of the checks themselves): ``executor`` (a callable wrapping the tapped
    executor), ``controller`` (wrapping the controller), ``log`` (wrapping the runner's
    :class:`~mammobot_oc.control.runner.CycleLog`).
    """
    from ..control import Reference, StopRules, run
    from ..control.runner import CycleLog
    from ..rig import load_rig
    hooks = hooks or {}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cycles_path = out / "cycles.csv"
    wall0 = time.monotonic()
    threads_before = set(threading.enumerate())
    children_before = _children()
    controller = _controller(plan.controller)   # built before the fd count: it stays
    fds_before = _fds()
    rng = np.random.default_rng(plan.seed)
    hw = campaign_hardware(plan.rig)
    ctrl_c = _CtrlC()
    records = _Records()
    file_handler = logging.FileHandler(out / "executor.log", mode="w")
    file_handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    package = logging.getLogger("mammobot_oc")
    package.addHandler(file_handler)
    package.addHandler(records)
    old_level = package.level
    if package.getEffectiveLevel() > logging.INFO:
        package.setLevel(logging.INFO)
    exception, raised, uncaught, operator, open_failed = "", False, False, False, False
    outcome_reason, n_outcomes, safe_at_stop, safe_after, detail = "", 0, None, False, ""
    violations: list[str] = []
    tap = observer = view = solver = None
    log_obj = None
    try:
        rig = load_rig(plan.rig, seed=plan.seed, hardware=hw)
        with rig:
            emulator = rig.emulator
            # the bus side: the emulator's register history from its start (open included)
            twin_tap = None if emulator is not None else _TwinTap(rig.executor)
            tap = TappedExecutor(rig.executor, plan, ctrl_c, emulator)
            executor = hooks["executor"](tap) if "executor" in hooks else tap
            observer = FaultyObserver(rig.observer, plan, rng, ctrl_c)
            view = _ControllerView(controller, plan, ctrl_c)
            ctl = hooks["controller"](view) if "controller" in hooks else view
            if plan.fault in ("mpc_fail", "mpc_late"):
                solver = SolverFault(controller, plan, lambda: view.steps)
            reference = Reference.targets(np.array([plan.target_m]))
            rules = StopRules(max_cycles=MAX_CYCLES[plan.rig], max_rig_s=1e6, max_wall_s=1e6)
            log_obj = CycleLog(cycles_path, tuple(getattr(ctl, "log_fields", ())))
            if "log" in hooks:
                log_obj = hooks["log"](log_obj)
            try:
                result = run(_RigView(rig, observer, executor), ctl, reference, log=log_obj,
                             rules=rules)
                n_outcomes = len(result.outcomes)
                outcome_reason = result.outcomes[-1].reason if result.outcomes else ""
            except BaseException as exc:      # noqa: BLE001 - every end is checked below
                raised = True
                exception = f"{type(exc).__name__}: {exc}"
                if isinstance(exc, KeyboardInterrupt) and not ctrl_c.fired:
                    operator = True
            finally:
                ctrl_c.disarm()
                log_obj.close()
                if solver is not None:
                    solver.restore()
            tap.join()
            stopped = raised or tap.inner.state == "faulted"
            # the state the run left behind, before the rig is closed
            if stopped:
                if emulator is not None:
                    safe_at_stop, detail = _bus_safe(emulator, 0.0 if plan.fault not in CUT_KINDS
                                                     else SAFE_WAIT_S)
                else:
                    safe_at_stop, detail = twin_tap.safe()
            rig.executor.close()              # vent, torque off, port released (idempotent)
            if emulator is not None:
                safe_after, d2 = _bus_safe(emulator, SAFE_WAIT_S)
                goals, pressures = _bus_goals(hw, emulator.history())
                tick = 2 * math.pi / 4096
                violations = check_goals(hw, goals, pressures, angle_tol=1.01 * tick,
                                         pressure_tol=100.0)
            else:
                safe_after, d2 = twin_tap.safe()
                goals = [{a: getattr(g, a) for a in hw.enabled_axes()} for g in twin_tap.goals]
                violations = check_goals(hw, goals, twin_tap.pressures, angle_tol=1e-9,
                                         pressure_tol=1e-6)
            detail = f"at stop: {detail}; closed: {d2}" if stopped else f"closed: {d2}"
    except BaseException as exc:              # noqa: BLE001 - outside the runner: uncaught
        ctrl_c.disarm()
        if tap is not None:
            tap.join()
        from ..hardware.errors import HardwareError
        from ..rig.errors import RigError
        if isinstance(exc, KeyboardInterrupt) and not ctrl_c.fired:
            operator = True
        elif tap is None and isinstance(exc, (HardwareError, RigError)):
            # the rig did not open (before any fault: e.g. the emulator's process starved past
            # the packet timeouts on a loaded machine): the toolbox's own one-line error; no
            # cycle ran, so no row can be lost; counted apart (open_failures)
            open_failed = True
            exception = f"the rig did not open: {type(exc).__name__}: {exc}"
        else:
            uncaught = True
            exception = (exception + " / " if exception else "") + \
                f"outside the run: {type(exc).__name__}: {exc}"
            (out / "traceback.txt").write_text(traceback.format_exc())
    finally:
        package.removeHandler(file_handler)
        package.removeHandler(records)
        package.setLevel(old_level)
        file_handler.close()
    applied = tap.applied if tap is not None else 0
    lost, rows, last_reason, present = _check_rows(cycles_path, applied, raised, n_outcomes)
    if open_failed:
        lost, present = 0, True
    stopped = raised or (tap is not None and tap.inner.state == "faulted") or \
        outcome_reason == "executor not ready"
    if stopped:
        logged = any(m.startswith("safe stop") for m in records.messages)
        reason_logged = present and logged
    else:
        reason_logged = present
    if raised and not uncaught and last_reason == "" and not present:
        uncaught = True                      # an exception that passed the runner's safety net
    leaks = _leaks(threads_before, children_before, fds_before)
    fired = any(getattr(o, "fired", False) for o in (tap, observer, view, solver)) or ctrl_c.fired
    if uncaught:
        outcome = "error"
    elif open_failed:
        outcome = "open_failed"
    elif not stopped:
        outcome = "finished"
    else:
        outcome = "safe_stop"
    res = EpisodeResult(plan, outcome, last_reason or outcome_reason, fired, applied, rows,
                        tuple(violations), safe_at_stop, safe_after, detail, reason_logged, lost,
                        exception, uncaught, tuple(leaks["threads"]), tuple(leaks["processes"]),
                        leaks["fds"], time.monotonic() - wall0, operator)
    if res.unsafe_end and res.outcome == "safe_stop":
        res = dataclasses.replace(res, outcome="unsafe")
    return res


# ---------------------------------------------------------------------------- the campaign
@dataclasses.dataclass(frozen=True, eq=False)
class CampaignResult:
    """The summary (``summary.json``), the episodes' rows and the files written."""

    summary: dict
    rows: list
    paths: dict

    def table(self) -> str:
        s = self.summary
        lines = [f"campaign seed {s['seed']}: {s['episodes']} episodes in {s['wall_s']:.0f} s "
                 f"({s['workers']} worker(s))"]
        lines += [f"  {k:22s} {s[k]}" for k in SUMMARY_KEYS]
        lines.append(f"  {'open_failures':22s} {s.get('open_failures', 0)}  (the rig did not open; no cycle ran)")
        lines.append("  fault                  episodes  fired  finished  safe_stops  problems")
        for kind, m in s["mix"].items():
            lines.append(f"  {kind:22s} {m['episodes']:8d} {m['fired']:6d} {m['finished']:9d} "
                         f"{m['safe_stops']:11d} {m['problems']:9d}")
        return "\n".join(lines)

    def to_json(self) -> str:
        return json.dumps(self.summary, indent=2)


def _problems(row: dict) -> int:
    return int(bool(int(row["limit_violations"]) or int(row["unsafe_end"]) or int(row["lost_rows"])
                    or int(row["uncaught"]) or row["leaked_threads"] or row["leaked_processes"]))


def summarize(rows: list[dict], *, seed: int, planned: int, wall_s: float, workers: int,
              kinds=FAULT_KINDS) -> dict:
    """The figures of ``summary.json`` from the episodes' rows."""
    def count(pred):
        return sum(1 for r in rows if pred(r))
    mix = {}
    for kind in kinds:
        mine = [r for r in rows if r["fault"] == kind]
        mix[kind] = {"episodes": len(mine), "fired": sum(int(r["fault_fired"]) for r in mine),
                     "finished": sum(r["outcome"] == "finished" for r in mine),
                     "safe_stops": sum(r["outcome"] == "safe_stop" for r in mine),
                     "problems": sum(_problems(r) for r in mine),
                     "emulator": sum(r["rig"] == "emulator" for r in mine)}
    reasons: dict = {}
    for r in rows:
        key = r["stop_reason"].split(":")[0][:60] if r["stop_reason"] else ""
        reasons[key] = reasons.get(key, 0) + 1
    return {
        "seed": seed, "planned": planned, "complete": len(rows) >= planned,
        "episodes": len(rows),
        "finished": count(lambda r: r["outcome"] == "finished"),
        "safe_stops": count(lambda r: r["outcome"] == "safe_stop"),
        "open_failures": count(lambda r: r["outcome"] == "open_failed"),
        "limit_violations": sum(int(r["limit_violations"]) for r in rows),
        "unsafe_ends": count(lambda r: int(r["unsafe_end"])),
        "lost_rows": sum(int(r["lost_rows"]) for r in rows),
        "uncaught_exceptions": count(lambda r: int(r["uncaught"])),
        "leaked_processes": count(lambda r: bool(r["leaked_processes"]) or bool(r["leaked_threads"])),
        "leaked_threads": count(lambda r: bool(r["leaked_threads"])),
        "leaked_fds": count(lambda r: int(r["leaked_fds"]) > 0),
        "faults_fired": count(lambda r: int(r["fault_fired"])),
        "wall_s": wall_s, "workers": workers,
        "episode_wall_s": {"sim": _mean([r for r in rows if r["rig"] == "sim"]),
                           "emulator": _mean([r for r in rows if r["rig"] == "emulator"])},
        "mix": mix, "stop_reasons": dict(sorted(reasons.items(), key=lambda kv: -kv[1])),
        "table": rows,
    }


def _mean(rows) -> float | None:
    return round(float(np.mean([float(r["wall_s"]) for r in rows])), 2) if rows else None


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def _worker_init() -> None:
    # an injected Ctrl-C is a real SIGINT to the worker; the operator's Ctrl-C reaches the
    # whole process group and ends the episode the same way (then discarded and re-run on resume)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from ..hardware.dxl_bus import TIMEOUT_SCALE_ENV
    os.environ.setdefault(TIMEOUT_SCALE_ENV, "10")


def _episode_job(args) -> dict:
    seed, index, kinds, out = args
    plan = plan_episode(seed, index, kinds)
    try:
        res = run_episode(plan, Path(out) / "episodes" / f"{index:04d}")
    except BaseException as exc:              # noqa: BLE001 - the harness itself failed
        return {"episode": index, "_harness_error": f"{type(exc).__name__}: {exc}",
                "_operator": isinstance(exc, KeyboardInterrupt)}
    row = res.row()
    row["_operator"] = res.operator_interrupt
    return row


def run_campaign(episodes: int, seed: int, out: str | Path, *, workers: int = 0,
                 kinds: Iterable[str] = FAULT_KINDS, progress: bool = True, fresh: bool = False,
                 stream=None) -> CampaignResult:
    """Run (or resume) the campaign; see the module docstring.

    ``workers``: 0 runs the episodes in this process; N > 0 in N worker processes (the emulator
    episodes mostly wait on the real-time duty cycle, so a few workers overlap well).
    ``fresh``: start over in ``out`` (else the episodes already in ``episodes.csv`` are kept).
    """
    kinds = tuple(kinds)
    bad = [k for k in kinds if k not in FAULT_KINDS]
    if bad or not kinds:
        raise CampaignError(f"unknown fault kind(s) {', '.join(bad) or '(none given)'}; known: "
                            f"{', '.join(FAULT_KINDS)}")
    for name, value in (("episodes", episodes), ("seed", seed), ("workers", workers)):
        if isinstance(value, bool) or not isinstance(value, int) or value < (1 if name == "episodes" else 0):
            raise CampaignError(f"campaign: {name} must be a {'positive' if name == 'episodes' else 'non-negative'} "
                                f"integer, got {value!r}")
    stream = sys.stderr if stream is None else stream
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"summary": out / "summary.json", "episodes": out / "episodes.csv",
             "config": out / "campaign.json"}
    config = {"seed": seed, "kinds": list(kinds)}
    rows: list[dict] = []
    if not fresh and paths["config"].is_file() and paths["episodes"].is_file():
        previous = json.loads(paths["config"].read_text())
        if previous != config:
            raise CampaignError(f"{out}: holds a campaign with {previous}, not {config}; "
                                f"use another --out or --fresh")
        with open(paths["episodes"], newline="") as f:
            rows = [r for r in csv.DictReader(f) if int(r["episode"]) < episodes]
        rows = list({int(r["episode"]): r for r in rows}.values())
    _write_json(paths["config"], config)
    done = {int(r["episode"]) for r in rows}
    todo = [i for i in range(episodes) if i not in done]
    # rewrite the kept rows (a torn last line of an interrupted run is dropped)
    f = open(paths["episodes"], "w", newline="")
    writer = csv.DictWriter(f, fieldnames=EPISODE_COLUMNS, extrasaction="ignore")
    writer.writeheader()
    for r in sorted(rows, key=lambda r: int(r["episode"])):
        writer.writerow(r)
    f.flush()
    t0 = time.monotonic()
    prior_wall = 0.0
    if paths["summary"].is_file() and rows:
        try:
            prior_wall = float(json.loads(paths["summary"].read_text()).get("wall_s", 0.0))
        except (ValueError, OSError):
            prior_wall = 0.0

    def wall():
        return prior_wall + time.monotonic() - t0

    def record(row: dict) -> None:
        rows.append(row)
        writer.writerow(row)
        f.flush()
        summary = summarize(rows, seed=seed, planned=episodes, wall_s=round(wall(), 1),
                            workers=workers, kinds=kinds)
        _write_json(paths["summary"], summary)
        if progress:
            s = summary
            stream.write(f"[{len(rows):4d}/{episodes}] #{row['episode']:>4} {row['fault']:20s} "
                         f"{row['rig']:8s} {row['outcome']:9s} {float(row['wall_s']):5.1f} s | "
                         f"finished {s['finished']} safe {s['safe_stops']} violations "
                         f"{s['limit_violations']} unsafe {s['unsafe_ends']} lost {s['lost_rows']} "
                         f"uncaught {s['uncaught_exceptions']} leaked {s['leaked_processes']}\n")
            stream.flush()

    interrupted = False
    try:
        if workers == 0:
            old = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, signal.default_int_handler)
            try:
                for i in todo:
                    row = _episode_job((seed, i, kinds, str(out)))
                    if row.get("_operator") or "_harness_error" in row:
                        if row.get("_operator"):
                            interrupted = True
                            break
                        raise CampaignError(f"episode {i}: the campaign's harness failed: "
                                            f"{row['_harness_error']}")
                    record(row)
            finally:
                signal.signal(signal.SIGINT, old)
        else:
            _run_pool(todo, seed, kinds, out, workers, record)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        f.close()
    summary = summarize(rows, seed=seed, planned=episodes, wall_s=round(wall(), 1),
                        workers=workers, kinds=kinds)
    summary["interrupted"] = interrupted
    _write_json(paths["summary"], summary)
    return CampaignResult(summary, sorted(rows, key=lambda r: int(r["episode"])), paths)


def _worker_loop(tasks, results) -> None:
    """A worker process: episodes from ``tasks`` until the sentinel ``None`` or the operator's
    Ctrl-C (SIGINT from the parent): the running episode then ends through its safe stop."""
    _worker_init()
    try:
        for task in iter(tasks.get, None):
            row = _episode_job(task)
            results.put(row)
            if row.get("_operator"):
                return
    except KeyboardInterrupt:
        return


def _run_pool(todo, seed, kinds, out, workers, record) -> None:
    """The episodes on ``workers`` processes of our own (started, interrupted and joined here:
    an interrupted campaign leaves no worker behind)."""
    import multiprocessing as mp
    import queue as queue_mod
    ctx = mp.get_context("spawn")
    tasks, results = ctx.Queue(), ctx.Queue()
    procs = [ctx.Process(target=_worker_loop, args=(tasks, results), name=f"campaign-worker-{k}")
             for k in range(workers)]
    for task in todo:
        tasks.put((seed, task, kinds, str(out)))
    for _ in procs:
        tasks.put(None)
    for proc in procs:
        proc.start()
    remaining = len(todo)
    try:
        while remaining:
            try:
                row = results.get(timeout=1.0)
            except queue_mod.Empty:
                if not any(proc.is_alive() for proc in procs):
                    raise CampaignError(f"every worker ended with {remaining} episode(s) to go")
                continue
            remaining -= 1
            if row.get("_operator"):
                raise KeyboardInterrupt
            if "_harness_error" in row:
                raise CampaignError(f"episode {row['episode']}: the campaign's harness failed: "
                                    f"{row['_harness_error']}")
            record(row)
    except BaseException:
        # the running episodes end through their safe stop (an operator's Ctrl-C reaches them
        # too when it came from the terminal); their rows are not kept, a resume re-runs them
        for proc in procs:
            if proc.is_alive():
                with _suppress():
                    os.kill(proc.pid, signal.SIGINT)
        raise
    finally:
        deadline = time.monotonic() + 120.0
        for proc in procs:
            proc.join(max(0.0, deadline - time.monotonic()))
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
                proc.join(5.0)
        for q in (tasks, results):
            q.cancel_join_thread()
            q.close()


def _suppress():
    import contextlib
    return contextlib.suppress(OSError)
