"""Couple the bus emulator to the digital twin: servo motion on the emulated bus moves the twin.

A plant of the emulator (:class:`~mammobot_oc.hardware.emulator.PlantSpec`
``"mammobot_oc.rig.twin_coupling:CoupledTwin"`` with a :class:`TwinCoupling` as its
configuration, made by :func:`twin_plant`): inside the emulator's process, every ``step_s`` of wall-clock time the present
positions of the emulated servos (mapped to output angles with each axis's ``direction`` and
``zero_offset``) and the pressure device's present pressure (absolute, converted to the twin's
gauge pressure) are held for one twin step. So a program driving the rig through ``dynamixel-sdk``
and the emulator moves the simulated robot as it would move the real one; the twin's state is read
back through :meth:`~mammobot_oc.hardware.emulator.EmulatorProcess.plant_state`. The twin (and
CasADi) is imported only in the emulator's process. The coupling lives in the rig layer, which
knows both sides; the hardware layer only runs a plant it is handed.
"""

from __future__ import annotations

import dataclasses

from ..hardware.config import RigConfig, ServoAxisConfig
from ..hardware.emulator import PlantSpec
from ..params import P_ATM_PA, DriveParams
from ..params.actuators import AxisAngles

__all__ = ["TwinCoupling", "CoupledTwin", "twin_plant"]


@dataclasses.dataclass(frozen=True)
class TwinCoupling:
    """Which emulated servo is which twin axis, the drive ratios, the twin's seed and step."""

    axes: tuple[tuple[str, ServoAxisConfig], ...]
    drive: DriveParams = dataclasses.field(default_factory=DriveParams)
    seed: int = 0
    step_s: float = 0.05
    #: the twin's parameters (a ``TwinParams``; ``None``: the shipped defaults). Picklable.
    params: object | None = None
    #: the twin-side perturbations (a ``TwinPerturbations``; ``None``: none). Picklable.
    perturbations: object | None = None

    def __post_init__(self):
        if not self.step_s > 0:
            raise ValueError(f"TwinCoupling.step_s must be positive, got {self.step_s!r}")
        names = [name for name, _ in self.axes]
        if not set(names) <= {"insert", "tendon", "channel", "roll"}:
            raise ValueError(f"TwinCoupling axes must be insert/tendon/channel/roll, got {names}")


class CoupledTwin:
    """The twin stepped from the emulator's device states (runs in the emulator's process); a
    :class:`~mammobot_oc.hardware.emulator.BusPlant`."""

    def __init__(self, coupling: TwinCoupling):
        from ..twin import Twin, load_twin_params
        self.coupling = coupling
        params = coupling.params if coupling.params is not None else load_twin_params()
        self.twin = Twin(params.replace(drive=coupling.drive), seed=coupling.seed,
                         perturbations=coupling.perturbations)
        self.state = self.twin.reset()
        self._t = None

    def plant_state(self):
        """The twin's latest :class:`~mammobot_oc.twin.TwinState`."""
        return self.state

    def step(self, now: float, ticks_by_id: dict[int, int], pressure_abs: float) -> None:
        """Step the twin if ``step_s`` has passed since the last step (the first call starts
        the clock)."""
        if self._t is None:
            self._t = now
            return
        dt = now - self._t
        if dt < self.coupling.step_s:
            return
        angles = {"insert": 0.0, "tendon": 0.0, "channel": 0.0, "roll": 0.0}
        for name, axis in self.coupling.axes:
            angles[name] = axis.from_ticks(ticks_by_id[axis.id])
        # a stall of the emulator's process is not simulated time: cap the step
        dt = min(dt, 4 * self.coupling.step_s)
        self.state = self.twin.step(AxisAngles(**angles), pressure=pressure_abs - P_ATM_PA, dt=dt)
        self._t = now


def twin_plant(rig: RigConfig, *, seed: int = 0, params=None, step_s: float = 0.05,
               perturbations=None) -> PlantSpec:
    """The emulator plant that moves the twin from the servos of ``rig`` (its enabled axes, IDs,
    directions, zero offsets and drive ratios); ``params`` a ``TwinParams`` (``None``: defaults),
    ``perturbations`` a ``TwinPerturbations`` (``None``: none)."""
    axes = rig.enabled_axes()
    coupling = TwinCoupling(axes=tuple((a, rig.axis(a)) for a in axes), drive=rig.drive, seed=seed,
                            step_s=step_s, params=params, perturbations=perturbations)
    return PlantSpec("mammobot_oc.rig.twin_coupling:CoupledTwin", coupling, step_s=step_s)
