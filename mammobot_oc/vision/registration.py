"""Registration of the camera frame to the robot frame, and the accuracy check of paper III-C.

:func:`register_rigid` finds the rigid transform ``X_robot = R X_camera + t`` that best maps point
pairs in the least-squares sense (Kabsch / Arun et al. 1987: SVD of the cross-covariance of the
centred sets, with the reflection fix ``diag(1, 1, det(V U^T))``), and reports the residual of
every pair. :func:`accuracy_check` compares measured and reference positions at N locations, as
the paper compares the stereo rig with an EM tracker at 20 locations (1.26 mm RMS). Metres.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["RigidTransform", "Registration", "AccuracyReport", "register_rigid", "accuracy_check"]


@dataclasses.dataclass(frozen=True)
class RigidTransform:
    """``X_to = R X_from + t`` (m)."""

    R: np.ndarray
    t: np.ndarray

    def __post_init__(self):
        R = np.array(self.R, float).reshape(3, 3)
        t = np.array(self.t, float).reshape(3)
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) <= 0:
            raise ValueError("RigidTransform.R is not a rotation matrix")
        R.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "t", t)

    @classmethod
    def identity(cls) -> "RigidTransform":
        return cls(np.eye(3), np.zeros(3))

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform points (3,) or (N, 3)."""
        pts = np.asarray(points, float)
        return pts @ self.R.T + self.t

    def inverse(self) -> "RigidTransform":
        return RigidTransform(self.R.T, -self.R.T @ self.t)

    def to_dict(self) -> dict:
        return {"R": self.R.tolist(), "t_m": self.t.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> "RigidTransform":
        if not isinstance(data, dict) or set(data) != {"R", "t_m"}:
            raise ValueError(f"registration: expected keys R and t_m, got {data!r}")
        return cls(data["R"], data["t_m"])


@dataclasses.dataclass(frozen=True)
class Registration:
    """A fitted camera-to-robot transform with its residuals (m) per point pair."""

    transform: RigidTransform
    residuals: np.ndarray

    @property
    def rms_m(self) -> float:
        return float(np.sqrt(np.mean(self.residuals ** 2)))

    @property
    def max_m(self) -> float:
        return float(np.max(self.residuals))

    def __str__(self) -> str:
        return (f"registration of {self.residuals.size} point pairs: residual RMS "
                f"{self.rms_m * 1e3:.3f} mm, max {self.max_m * 1e3:.3f} mm")


def _pairs(src, dst) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(src, float)
    b = np.asarray(dst, float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape:
        raise ValueError(f"point pairs: expected two N x 3 arrays of equal shape, got {a.shape} "
                         f"and {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("point pairs: contain non-finite values")
    return a, b


def register_rigid(camera_points, robot_points) -> Registration:
    """Least-squares rigid transform taking ``camera_points`` onto ``robot_points`` (N x 3, m).

    Needs at least three points that are not collinear; coplanar points are fine (the reflection
    fix picks the proper rotation).
    """
    a, b = _pairs(camera_points, robot_points)
    if a.shape[0] < 3:
        raise ValueError(f"registration needs at least 3 point pairs, got {a.shape[0]}")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    A, B = a - ca, b - cb
    s = np.linalg.svd(A, compute_uv=False)
    if s[1] < 1e-6 * max(s[0], 1e-12):
        raise ValueError("registration: the points are (nearly) collinear; the rotation about "
                         "their line is undetermined")
    U, _, Vt = np.linalg.svd(A.T @ B)            # cross-covariance H = A^T B = U S V^T
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T      # reflection fix
    t = cb - R @ ca
    transform = RigidTransform(R, t)
    residuals = np.linalg.norm(transform.apply(a) - b, axis=1)
    return Registration(transform, residuals)


@dataclasses.dataclass(frozen=True)
class AccuracyReport:
    """Errors (m) of measured positions against reference positions at N locations."""

    errors: np.ndarray

    @property
    def n(self) -> int:
        return int(self.errors.size)

    @property
    def rms_m(self) -> float:
        return float(np.sqrt(np.mean(self.errors ** 2)))

    @property
    def median_m(self) -> float:
        return float(np.median(self.errors))

    @property
    def p95_m(self) -> float:
        return float(np.percentile(self.errors, 95))

    @property
    def max_m(self) -> float:
        return float(np.max(self.errors))

    def to_dict(self) -> dict:
        return {"n": self.n, "rms_mm": self.rms_m * 1e3, "median_mm": self.median_m * 1e3,
                "p95_mm": self.p95_m * 1e3, "max_mm": self.max_m * 1e3}

    def __str__(self) -> str:
        return (f"{self.n} locations: RMS {self.rms_m * 1e3:.3f} mm, median "
                f"{self.median_m * 1e3:.3f} mm, p95 {self.p95_m * 1e3:.3f} mm, max "
                f"{self.max_m * 1e3:.3f} mm")


def accuracy_check(measured, reference) -> AccuracyReport:
    """3-D errors of ``measured`` against ``reference`` positions (N x 3, same frame, m)."""
    a, b = _pairs(measured, reference)
    if a.shape[0] < 1:
        raise ValueError("accuracy check needs at least one location")
    return AccuracyReport(np.linalg.norm(a - b, axis=1))
