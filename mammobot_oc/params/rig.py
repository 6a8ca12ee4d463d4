"""Actuator kinematics and the low-level duty cycle (paper III-D), in SI units.

All values in SI units: metres per radian of servo rotation, pascals (absolute where the name says
``_abs``), seconds, radians. The rig's YAML writes them at the edge as ``mm/deg``, ``kPa``, ``deg``.
The same values drive the digital twin and the real servos, so a command means the same on both.
"""

from __future__ import annotations

import dataclasses
import math

from .base import ParamSet, param
from .units import P_ATM_PA

__all__ = ["DriveParams", "DutyCycleParams"]

_DEG = math.pi / 180.0


@dataclasses.dataclass(frozen=True)
class DriveParams(ParamSet):
    """Linear travel per servo angle for each axis (the paper leaves these open).

    Defaults are assumptions: a 10 mm capstan radius for catheter insertion and the active channel
    (0.1745 mm/deg, so that the duty cycle's 20 deg insertion step is about 3.5 mm, close to the
    paper's mean sheath-catheter distance of 3.1-3.5 mm) and a 3 mm spool for the tendon
    (0.0524 mm/deg, so 5 mm of pull is about 95 deg).
    """

    kind = "drive parameters"

    insert_per_rad: float = param(0.010, "m/rad", "catheter insertion travel per servo angle",
                                  bounds=(0.0, 1.0), open_lower=True,
                                  source="assumption: 10 mm capstan radius", edge_unit="mm/deg")
    tendon_per_rad: float = param(0.003, "m/rad", "tendon pull per servo angle",
                                  bounds=(0.0, 1.0), open_lower=True,
                                  source="assumption: 3 mm spool radius", edge_unit="mm/deg")
    channel_per_rad: float = param(0.010, "m/rad", "active-channel (sheath feed) travel per angle",
                                   bounds=(0.0, 1.0), open_lower=True,
                                   source="assumption: 10 mm capstan radius", edge_unit="mm/deg")


@dataclasses.dataclass(frozen=True)
class DutyCycleParams(ParamSet):
    """The growth / retraction duty cycle of paper III-D."""

    kind = "duty-cycle parameters"

    t1: float = param(1.0, "s", "high-pressure phase duration", bounds=(0.0, 60.0), open_lower=True,
                      source="paper III-D")
    t2: float = param(1.0, "s", "low-pressure phase duration", bounds=(0.0, 60.0), open_lower=True,
                      source="paper III-D")
    p_high_abs: float = param(135e3, "Pa", "high (growth) pressure, absolute",
                              bounds=(P_ATM_PA, 400e3), source="paper III-D", edge_unit="kPa")
    p_low_abs: float = param(105e3, "Pa", "low (steering) pressure, absolute",
                             bounds=(P_ATM_PA, 400e3), source="paper III-D", edge_unit="kPa")
    p_max_abs: float = param(150e3, "Pa", "pressure never exceeded (rupture safety)",
                             bounds=(P_ATM_PA, 400e3), source="assumption: 15 kPa over the high level",
                             edge_unit="kPa")
    insert_step: float = param(20 * _DEG, "rad", "catheter forward step in the high phase",
                               bounds=(0.0, 2 * math.pi), source="paper III-D", edge_unit="deg")
    retract_step: float = param(15 * _DEG, "rad", "catheter backward step in the low phase",
                                bounds=(0.0, 2 * math.pi), source="paper III-D", edge_unit="deg")
    feed_step: float = param(10 * _DEG, "rad", "active-channel forward step in the high phase",
                             bounds=(0.0, 2 * math.pi), source="paper III-D", edge_unit="deg")

    def check_consistency(self) -> list[str]:
        errors = []
        if self.p_low_abs > self.p_high_abs:
            errors.append("p_low_abs must not exceed p_high_abs")
        if self.p_high_abs > self.p_max_abs:
            errors.append(f"p_high_abs = {self.p_high_abs / 1e3:g} kPa exceeds the safety limit "
                          f"p_max_abs = {self.p_max_abs / 1e3:g} kPa")
        if self.retract_step >= self.insert_step:
            errors.append(f"retract_step ({math.degrees(self.retract_step):g} deg) must be smaller "
                          f"than insert_step ({math.degrees(self.insert_step):g} deg), or a growth "
                          f"cycle never advances the catheter")
        return errors

    @property
    def p_high_gauge(self) -> float:
        """High pressure as gauge pressure (Pa), the models' convention."""
        return self.p_high_abs - P_ATM_PA

    @property
    def p_low_gauge(self) -> float:
        """Low pressure as gauge pressure (Pa)."""
        return self.p_low_abs - P_ATM_PA
