"""Actuator kinematics of the twin: servo angles to travel, backlash (play), base frames.

All values in SI units (rad, m). The travel per servo angle is the rig's ``DriveParams``, so the same
commands mean the same on the twin and on the real servos.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["play", "rotation_y", "rotation_about", "base_rotation"]


def play(previous_output: float, new_input: float, half_width: float) -> float:
    """Play (backlash) operator: the output follows the input only outside a dead band.

    ``y = clip(y_prev, x - w, x + w)``: after a reversal the output waits until the input has
    travelled ``2 w``. With ``w = 0`` the output is the input.
    """
    if half_width < 0:
        raise ValueError(f"play half-width must be >= 0, got {half_width!r}")
    return float(min(max(previous_output, new_input - half_width), new_input + half_width))


def rotation_y(angle: float) -> np.ndarray:
    """Right-handed rotation about ``y`` by ``angle`` (rad)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Right-handed rotation about a unit ``axis`` by ``angle`` (Rodrigues)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def base_rotation(tilt: float, tilt_azimuth: float, roll: float) -> np.ndarray:
    """Bending-plane frame to robot frame: roll about ``y``, then tilt the base tangent.

    The tilt turns ``y`` by ``tilt`` toward the direction ``(cos az, 0, sin az)`` in the x-z plane,
    about the axis ``y x (cos az, 0, sin az)``.
    """
    R = rotation_y(roll)
    if tilt != 0.0:
        toward = np.array([math.cos(tilt_azimuth), 0.0, math.sin(tilt_azimuth)])
        R = rotation_about(np.cross([0.0, 1.0, 0.0], toward), tilt) @ R
    return R
