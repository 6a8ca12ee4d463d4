"""Inputs and outputs of the twin's stepping API: actuator positions and the robot's state.

All values in SI units (rad, m, N, Pa, s), robot frame: origin at the base, ``y`` along insertion,
``x`` lateral toward the tendon side, ``z = x cross y``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..params.actuators import AxisAngles

__all__ = ["ActuatorPositions", "TwinState"]


#: Servo output angles (rad) relative to the zero pose: the params layer's
#: :class:`~mammobot_oc.params.actuators.AxisAngles`, the one type the hardware layer uses too.
#: Zero pose: catheter retracted, tendon unpulled, active channel at home.
ActuatorPositions = AxisAngles


@dataclasses.dataclass(frozen=True)
class TwinState:
    """The twin's state after a step (SI, robot frame). Ground truth: no measurement noise."""

    t: float                          #: time (s)
    catheter_centreline: np.ndarray   #: (N, 3) base to catheter tip (m)
    sheath_centreline: np.ndarray     #: (M, 3) base to sheath tip, overhang included (m)
    catheter_tip: np.ndarray          #: (3,) m
    sheath_tip: np.ndarray            #: (3,) m
    catheter_length: float            #: catheter length beyond the base (m)
    sheath_length: float              #: everted sheath length (m)
    tendon_tension: float             #: tendon tension at the drive (N)
    tendon_tension_tip: float         #: tendon tension at the tip anchor (N)
    tendon_displacement: float        #: tendon travel at the drive after backlash (m)
    tip_angle: float                  #: catheter tip tangent angle in the bending plane (rad)
    curvature_fit: float              #: curvature of the best CC fit of the catheter centreline (1/m)
    pressure: float                   #: sheath gauge pressure held over the step (Pa)
    tail_tension: float               #: tension in the sheath's tail, P A / 2 (N)
    catheter_radius: float            #: m
    sheath_radius: float              #: m
    marker_length: float              #: dark tip marker length (m)
    stalled: bool                     #: growth demanded by the feed but pressure below threshold
    slack: bool                       #: tendon slack (zero tension)
    collapsed: bool                   #: sheath kinked (overhang moment above collapse) or flaccid
    actuators: ActuatorPositions      #: actuator positions realised after backlash
    growth_stall: bool = False        #: a growth stall (perturbation) holds the tip over this step
    solver_rounds: int = 0            #: Newton rounds used by the rod solve (three iterations each)
    catheter_arclength: np.ndarray | None = None   #: (N,) arc length of each centreline node (m)

    @property
    def delta_s(self) -> float:
        """Sheath-catheter misalignment, catheter length minus sheath length (m)."""
        return self.catheter_length - self.sheath_length

    @property
    def tip_distance(self) -> float:
        """Distance between the catheter tip and the sheath tip (m)."""
        return float(np.linalg.norm(self.catheter_tip - self.sheath_tip))
