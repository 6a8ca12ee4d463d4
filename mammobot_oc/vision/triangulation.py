"""Triangulation of matched points of a calibrated pair, without rectifying whole frames.

Only the detected points are undistorted (``undistortPoints``), then triangulated linearly with
the projection matrices ``[I | 0]`` and ``[R | T]`` in normalised coordinates (HARDWARE_NOTES:
this costs microseconds where rectifying two 1280x720 frames costs milliseconds). The epipolar
check measures, in right-image pixels, how far the right point lies from the epipolar line of the
left point (``l = E x_l``, the essential matrix ``E = [T]x R``), before anything is triangulated.

:class:`PointTriangulator` holds the per-rig constants (projection and essential matrices) so that
a tracker, which triangulates a handful of points per frame, builds them once and not per call.
"""

from __future__ import annotations

import cv2
import numpy as np

from .camera import StereoCalibration

__all__ = ["PointTriangulator", "epipolar_distance_px", "triangulate", "reprojection_px",
           "epipolar_distance_normalised", "triangulate_normalised"]


class PointTriangulator:
    """Triangulation and the epipolar check for one calibrated pair, its constants built once.

    Parameters
    ----------
    calib : StereoCalibration
        The pair; ``X_r = R X_l + T``.
    """

    def __init__(self, calib: StereoCalibration):
        self.calib = calib
        self._P1 = np.hstack([np.eye(3), np.zeros((3, 1))])          # [I | 0]
        self._P2 = np.hstack([calib.R, calib.T.reshape(3, 1)])       # [R | T]
        self._Et = np.ascontiguousarray(calib.essential.T)
        self._f_right = 0.5 * (calib.right.K[0, 0] + calib.right.K[1, 1])  # normalised -> px

    def epipolar_px(self, xl: np.ndarray, xr: np.ndarray) -> np.ndarray:
        """Distance (right-image px) of each normalised right point (N x 2) from the epipolar
        line of its normalised left point (N x 2)."""
        # l_r = E (x_l, 1), one row per point; the residual is l_r . (x_r, 1)
        lines = xl @ self._Et[:2] + self._Et[2]
        num = np.abs(np.add.reduce(lines[:, :2] * xr, axis=1) + lines[:, 2])
        den = np.hypot(lines[:, 0], lines[:, 1])
        return self._f_right * num / np.maximum(den, 1e-15)

    def triangulate(self, xl: np.ndarray, xr: np.ndarray) -> np.ndarray:
        """3-D points (N x 3, m, left camera frame) of normalised matched points (N x 2 each)."""
        X = cv2.triangulatePoints(self._P1, self._P2, np.ascontiguousarray(xl.T, np.float64),
                                  np.ascontiguousarray(xr.T, np.float64))
        return (X[:3] / X[3]).T


def _normalised(calib: StereoCalibration, left_px, right_px) -> tuple[np.ndarray, np.ndarray]:
    lp = np.asarray(left_px, float).reshape(-1, 2)
    rp = np.asarray(right_px, float).reshape(-1, 2)
    if lp.shape != rp.shape:
        raise ValueError(f"left and right points differ in number: {lp.shape[0]} vs {rp.shape[0]}")
    return calib.left.normalize(lp), calib.right.normalize(rp)


def epipolar_distance_px(calib: StereoCalibration, left_px, right_px) -> np.ndarray:
    """Distance (right-image px) of each right point from the left point's epipolar line."""
    return epipolar_distance_normalised(calib, *_normalised(calib, left_px, right_px))


def epipolar_distance_normalised(calib: StereoCalibration, xl: np.ndarray,
                                 xr: np.ndarray) -> np.ndarray:
    """:func:`epipolar_distance_px` for already undistorted, normalised points (N x 2 each)."""
    return PointTriangulator(calib).epipolar_px(np.asarray(xl, float), np.asarray(xr, float))


def triangulate(calib: StereoCalibration, left_px, right_px) -> np.ndarray:
    """3-D points (N x 3, m, left camera frame) from matched distorted pixels (N x 2 each)."""
    return triangulate_normalised(calib, *_normalised(calib, left_px, right_px))


def triangulate_normalised(calib: StereoCalibration, xl: np.ndarray, xr: np.ndarray) -> np.ndarray:
    """:func:`triangulate` for already undistorted, normalised points (N x 2 each)."""
    return PointTriangulator(calib).triangulate(np.asarray(xl, float), np.asarray(xr, float))


def reprojection_px(calib: StereoCalibration, points_left, left_px, right_px) -> np.ndarray:
    """Per point, the larger of the two reprojection errors (px) of triangulated points."""
    pl, pr = calib.project(points_left)
    el = np.linalg.norm(pl - np.asarray(left_px, float).reshape(-1, 2), axis=1)
    er = np.linalg.norm(pr - np.asarray(right_px, float).reshape(-1, 2), axis=1)
    return np.maximum(el, er)
