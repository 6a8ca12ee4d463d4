"""The simulated executor: the same duty cycle, limits and safe stop, driving the digital twin.

Time is the twin's simulated clock: a phase of ``t1`` seconds is ``t1 / step`` twin steps, whatever
the wall-clock cost. The servos move toward their goals at each axis's configured speed (as the
MX-64AR does at its profile velocity; speed 0 means the MX-64AR's no-load 63 rpm), the regulator
holds the set-point (converted to the twin's gauge pressure), venting drops it to 0 gauge, and
torque off freezes the axes where they are. The simulated clock stands still between commands,
so no watchdog runs here. The twin's drive ratios are replaced by the rig configuration's, so a
command means the same travel on both executors. :meth:`SimExecutor.home` runs the homing
phases on the twin and then resets it (friction and backlash memories cleared), the clock going on.
The twin-side perturbations (growth stalls, sheath set-back, parameter spread) act inside the twin,
so the reports and the truth are what the perturbed twin did.
"""

from __future__ import annotations

import math

from ..hardware.config import AXES, RigConfig
from ..hardware.cycle_executor import CycleExecutor, Reading
from ..hardware.duty_cycle import axis_speed
from ..hardware.errors import HardwareError
from ..hardware.executor import ActuatorReport, AxisAngles
from ..params import P_ATM_PA
from ..twin import Twin, TwinParams, TwinPerturbations, TwinState, load_twin_params

__all__ = ["SimExecutor", "TRACE_FIELDS"]

#: Columns of a :attr:`SimExecutor.trace` row (one per twin step; rig clock, mm at this edge).
TRACE_FIELDS = ("t_s", "pressure_kpa_gauge", "sheath_length_mm", "catheter_length_mm",
                "channel_travel_mm", "growth_stall")


class SimExecutor(CycleExecutor):
    """Executor on the twin. ``step`` is the twin's time step within a phase (s)."""

    uses_watchdog = False

    def __init__(self, config: RigConfig, *, twin_params: TwinParams | None = None, seed: int = 0,
                 step: float = 0.05, perturbations: TwinPerturbations | None = None):
        if not step > 0:
            raise ValueError(f"SimExecutor step must be positive, got {step!r}")
        super().__init__(config, clock=lambda: self._t)
        self.twin_params = twin_params
        self.seed = seed
        #: the twin-side perturbation profiles (``None``: none); the twin draws them from ``seed``
        self.perturbations = perturbations
        self.step = step
        self.twin: Twin | None = None
        #: the twin's latest state (ground truth); ``None`` until opened
        self.twin_state: TwinState | None = None
        #: set to a list to record every twin step inside the phases (:data:`TRACE_FIELDS`);
        #: ``None`` (default): nothing recorded
        self.trace: list | None = None
        self._t = 0.0
        self._angles = AxisAngles()
        self._target = AxisAngles()
        self._pressure_abs = P_ATM_PA
        self._torque = False

    # ------------------------------------------------------------------ primitives
    def _open_backend(self) -> AxisAngles:
        params = self.twin_params or load_twin_params()
        self.twin = Twin(params.replace(drive=self.config.drive), seed=self.seed,
                         perturbations=self.perturbations)
        self.twin_state = self.twin.reset()
        self._angles = self._target = AxisAngles()
        self._pressure_abs = P_ATM_PA
        self._torque = True
        return self._angles

    def _close_backend(self) -> None:
        self.twin = None

    def _write_goals(self, goals: AxisAngles) -> None:
        if self.twin is None:
            raise HardwareError("SimExecutor is not open")
        self._target = goals

    def _set_pressure(self, pressure_abs: float) -> None:
        self._pressure_abs = min(pressure_abs, self.config.duty_cycle.p_max_abs)

    def _read_backend(self) -> Reading:
        moving = any(abs(getattr(self._target, a) - getattr(self._angles, a)) > 1e-12 for a in AXES)
        return Reading(self._angles, self._target, self._pressure_abs,
                       self._pressure_abs <= P_ATM_PA, moving and self._torque)

    def _vent_and_torque_off(self) -> list[str]:
        self._pressure_abs = P_ATM_PA
        self._torque = False
        if self.twin is not None:
            self._advance(self.step)          # the twin sees the vented sheath
        return []

    def _wait_phase(self, deadline: float) -> None:
        while self._t < deadline - 1e-12:
            self._advance(min(self.step, deadline - self._t))

    def home(self) -> ActuatorReport:
        """The homing phases on the twin, then a reset of the twin: an exact retracted start."""
        with self._lock:
            report = super().home()
            if self.state == "ready" and self.twin is not None:
                self.twin_state = self.twin.reset()
                self._angles = self._target = self._goals = AxisAngles()
            return report

    # ------------------------------------------------------------------ twin stepping
    def _advance(self, dt: float) -> None:
        if self._torque:
            moved = {}
            for axis in AXES:
                now, goal = getattr(self._angles, axis), getattr(self._target, axis)
                reach = axis_speed(self.config, axis) * dt
                moved[axis] = goal if abs(goal - now) <= reach else now + math.copysign(reach, goal - now)
            self._angles = AxisAngles(**moved)
        self.twin_state = self.twin.step(self._angles, pressure=self._pressure_abs - P_ATM_PA, dt=dt)
        self._t += dt
        if self.trace is not None:
            st, channel_per_rad = self.twin_state, self.config.drive.channel_per_rad
            self.trace.append({"t_s": self._t, "pressure_kpa_gauge": st.pressure * 1e-3,
                               "sheath_length_mm": st.sheath_length * 1e3,
                               "catheter_length_mm": st.catheter_length * 1e3,
                               "channel_travel_mm": self._angles.channel * channel_per_rad * 1e3,
                               "growth_stall": st.growth_stall})
