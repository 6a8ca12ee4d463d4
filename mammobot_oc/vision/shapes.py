"""The shapes the synthetic rig renders: tubes (centreline + radius), the tip marker, occluders.

The vision layer does not know the twin: it renders any :class:`RobotShape` it is handed.
:meth:`RobotShape.from_state` reads the fields named in the twin's state contract
(``catheter_centreline``, ``sheath_centreline``, ``catheter_radius``, ``sheath_radius``,
``marker_length``) from any object that has them, without importing the twin. All lengths in m,
points in the robot frame (N x 3).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..models import cc_tip

__all__ = ["Tube", "Sphere", "RobotShape", "arc_centreline", "polyline_point_at"]


def _points(value, name: str) -> np.ndarray:
    pts = np.array(value, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise ValueError(f"{name}: expected an N x 3 array with N >= 2, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{name}: contains non-finite values")
    pts.setflags(write=False)
    return pts


@dataclasses.dataclass(frozen=True)
class Tube:
    """A tube: centreline from base to tip (N x 3, m) and radius (m)."""

    centreline: np.ndarray
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "centreline", _points(self.centreline, "Tube.centreline"))
        if not float(self.radius) > 0.0:
            raise ValueError(f"Tube.radius must be positive, got {self.radius!r}")

    @property
    def tip(self) -> np.ndarray:
        return self.centreline[-1]

    @property
    def length(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.centreline, axis=0), axis=1)))


@dataclasses.dataclass(frozen=True)
class Sphere:
    """An opaque ball (a tool, a finger) that can hide parts of the robot from a camera."""

    centre: np.ndarray
    radius: float
    bgr: tuple[float, float, float] = (90.0, 140.0, 170.0)

    def __post_init__(self):
        c = np.array(self.centre, float).reshape(3)
        c.setflags(write=False)
        object.__setattr__(self, "centre", c)
        if not float(self.radius) > 0.0:
            raise ValueError(f"Sphere.radius must be positive, got {self.radius!r}")


@dataclasses.dataclass(frozen=True)
class RobotShape:
    """What the cameras see: the catheter (dark marker over its last ``marker_length``), the
    translucent sheath (optional: a retracted robot has none), and occluders."""

    catheter: Tube
    sheath: Tube | None = None
    marker_length: float = 0.003
    occluders: tuple[Sphere, ...] = ()

    def __post_init__(self):
        if not 0.0 < float(self.marker_length) <= self.catheter.length + 1e-12:
            raise ValueError(f"marker_length {self.marker_length!r} m must be positive and at most "
                             f"the catheter length {self.catheter.length:.4g} m")
        object.__setattr__(self, "occluders", tuple(self.occluders))

    @property
    def catheter_tip(self) -> np.ndarray:
        return self.catheter.tip

    @property
    def sheath_tip(self) -> np.ndarray | None:
        return None if self.sheath is None else self.sheath.tip

    @classmethod
    def from_state(cls, state, occluders: tuple[Sphere, ...] = ()) -> "RobotShape":
        """Shape from any object with the twin's state fields (duck-typed; no twin import)."""
        try:
            catheter = Tube(state.catheter_centreline, state.catheter_radius)
            sheath_line = np.asarray(state.sheath_centreline, float)
            sheath = (Tube(sheath_line, state.sheath_radius)
                      if sheath_line.ndim == 2 and sheath_line.shape[0] >= 2
                      and np.linalg.norm(sheath_line[-1] - sheath_line[0]) > 1e-6 else None)
            marker = float(state.marker_length)
        except AttributeError as exc:
            raise ValueError(f"RobotShape.from_state: the state lacks a field: {exc}") from None
        return cls(catheter, sheath, min(marker, catheter.length), occluders)


def arc_centreline(length: float, curvature: float, roll: float = 0.0, n: int = 60,
                   start: float = 0.0) -> np.ndarray:
    """Points (n x 3, m) of a constant-curvature arc from the robot base, tangent to ``y``.

    Uses :func:`mammobot_oc.models.cc_tip` (x lateral, y along insertion) for arc lengths from
    ``start`` to ``length``, then rolls the bending plane by ``roll`` (rad) about ``y``.
    """
    s = np.linspace(start, length, n)
    x, y, _ = cc_tip(s, curvature)
    x, y = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    return np.column_stack([x * np.cos(roll), y, -x * np.sin(roll)])


def polyline_point_at(points: np.ndarray, s_from_tip: float) -> tuple[np.ndarray, int]:
    """Point at arc length ``s_from_tip`` back from the last point, and the index of the first
    original vertex after it (so ``[point] + points[index:]`` is the distal part)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    from_tip = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])  # distance of each vertex
    if s_from_tip >= from_tip[0]:
        return points[0].copy(), 1
    j = int(np.searchsorted(-from_tip, -s_from_tip, side="left"))  # first vertex with d <= s
    j = max(j, 1)
    d0, d1 = from_tip[j - 1], from_tip[j]
    w = (d0 - s_from_tip) / max(d0 - d1, 1e-15)
    return points[j - 1] + w * (points[j] - points[j - 1]), j
