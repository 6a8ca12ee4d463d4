"""What the vision layer hands the controller each frame: :class:`Observation` (robot frame, m)."""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["Observation"]

_NAN3 = (float("nan"),) * 3


def _vec3(value) -> np.ndarray:
    v = np.array(value, float).reshape(3)
    v.setflags(write=False)
    return v


@dataclasses.dataclass(frozen=True)
class Observation:
    """Tracked tip positions at time ``t`` (s), in the robot frame (m).

    ``valid`` says whether ``catheter_tip`` (the controller's feedback) can be used;
    ``sheath_valid`` the same for ``sheath_tip`` (used by the active alignment). An invalid
    position is NaN, never a stale or guessed value; ``reason`` says why it is invalid.
    ``confidence`` (0-1) is the lower of the two views' detection confidences for the catheter.
    """

    t: float
    catheter_tip: np.ndarray = dataclasses.field(default_factory=lambda: _vec3(_NAN3))
    sheath_tip: np.ndarray = dataclasses.field(default_factory=lambda: _vec3(_NAN3))
    valid: bool = False
    sheath_valid: bool = False
    confidence: float = 0.0
    reason: str = ""
    sheath_reason: str = ""

    def __post_init__(self):
        object.__setattr__(self, "catheter_tip", _vec3(self.catheter_tip))
        object.__setattr__(self, "sheath_tip", _vec3(self.sheath_tip))
        if self.valid and not np.all(np.isfinite(self.catheter_tip)):
            raise ValueError("Observation: a valid catheter tip must be finite")
        if self.sheath_valid and not np.all(np.isfinite(self.sheath_tip)):
            raise ValueError("Observation: a valid sheath tip must be finite")

    @property
    def tip_distance_m(self) -> float:
        """Catheter-tip to sheath-tip distance (NaN unless both are valid)."""
        if not (self.valid and self.sheath_valid):
            return float("nan")
        return float(np.linalg.norm(self.catheter_tip - self.sheath_tip))

    def to_dict(self) -> dict:
        """A flat row for logs (positions in mm at this edge)."""
        row = {"t_s": self.t, "valid": self.valid, "sheath_valid": self.sheath_valid,
               "confidence": self.confidence, "reason": self.reason,
               "sheath_reason": self.sheath_reason}
        for name, v in (("catheter", self.catheter_tip), ("sheath", self.sheath_tip)):
            for axis, value in zip("xyz", v):
                row[f"{name}_{axis}_mm"] = float(value) * 1e3
        return row
