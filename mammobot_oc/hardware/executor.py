"""The executor protocol: what control hands down (a :class:`Command`) and gets back (a report).

A command is the controller's request for *one cycle*, relative to where the actuators are:

- ``insert_m``: signed catheter insertion (m). Non-zero runs one growth (> 0) or retraction (< 0)
  duty cycle (paper III-D); its net insertion is the configured step (about 0.87 mm with the
  default drives) or, for a smaller request, the cycle scaled down to exactly that request.
  Zero runs a steering-only phase at the low pressure.
- ``tendon_m``: signed tendon pull (m), made in the phase ``tendon_phase`` names.
- ``roll_rad``: signed catheter roll (rad), made with the tendon move.

Every backend (simulated twin, Dynamixel rig) implements :class:`Executor`; the controller never
knows which one it drives. Values are SI; angles are servo output angles relative to the zero pose.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Protocol, runtime_checkable

__all__ = ["Command", "AxisAngles", "PhaseRecord", "ActuatorReport", "Executor"]


@dataclasses.dataclass(frozen=True)
class Command:
    """One cycle's request: insertion and tendon pull in m, roll in rad (all relative)."""

    insert_m: float = 0.0
    tendon_m: float = 0.0
    roll_rad: float = 0.0
    #: "high" or "low": the duty-cycle phase in which the tendon and roll move (paper III-D)
    tendon_phase: str = "low"

    def __post_init__(self):
        for name in ("insert_m", "tendon_m", "roll_rad"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"Command.{name} must be a finite number, got {value!r}")
        if self.tendon_phase not in ("high", "low"):
            raise ValueError(f"Command.tendon_phase must be 'high' or 'low', got {self.tendon_phase!r}")


@dataclasses.dataclass(frozen=True)
class AxisAngles:
    """Servo output angles (rad) relative to the zero pose, per axis."""

    insert: float = 0.0
    tendon: float = 0.0
    channel: float = 0.0
    roll: float = 0.0

    def replace(self, **changes) -> "AxisAngles":
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class PhaseRecord:
    """One executed duty-cycle phase: when it started and ended (executor clock, s), what it set."""

    name: str
    t_start: float
    t_end: float
    pressure_abs: float
    goals: AxisAngles


@dataclasses.dataclass(frozen=True)
class ActuatorReport:
    """What the actuators did: read-back angles and travel, pressure, the phases run, and notes.

    ``notes`` holds every clip, refusal and hold of this call, as logged. ``state`` is "ready",
    "holding" (watchdog) or "faulted".
    """

    t: float
    angles: AxisAngles
    goals: AxisAngles
    insert_m: float
    tendon_m: float
    channel_m: float
    pressure_abs: float
    pressure_setpoint_abs: float
    vented: bool
    moving: bool
    phases: tuple[PhaseRecord, ...] = ()
    notes: tuple[str, ...] = ()
    state: str = "ready"


@runtime_checkable
class Executor(Protocol):
    """Open/close, apply a command, report what the actuators did, stop safely."""

    def open(self) -> None: ...

    def close(self) -> None: ...

    def apply(self, command: Command) -> ActuatorReport: ...

    def read(self) -> ActuatorReport: ...

    def safe_stop(self, reason: str) -> None: ...

    def __enter__(self): ...

    def __exit__(self, *exc): ...
