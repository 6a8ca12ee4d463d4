"""Axial mechanics of the twin: eversion growth, sheath feed, tail tension and insertion slip.

All values in SI units (m, Pa, N, s). Growth (PHYSICS.md): the sheath everts only above the
threshold pressure, at a speed proportional to ``P - P_th``, and never beyond the material the
active channel has fed (``feed_ratio`` of the feed travel, a half for an everting tube); when the
channel retracts, the tail pulls the sheath back with it. The tail carries ``P A / 2``.

Insertion slip: the pressurised tail squeezes the catheter, so moving the catheter against it takes
the drag ``mu_tail P 2 pi r_c`` per metre of contact, amplified around the bend by the capstan
factor ``exp(mu_tail |theta_tip|)``. Two effects follow. The drive's rollers creep under load: of a
commanded travel ``dx`` the catheter gets ``dx F_grip / (F_grip + drag)`` (lost for good). And
through the drive's compliance the catheter lags its command by up to ``drag x compliance`` (a play
operator whose width grows with the pressure, recovered when the drag drops). Forward steps at high
pressure lose more than backward steps at low pressure (the duty cycle), so the catheter falls
behind the sheath cycle by cycle, faster when long and bent, unless something corrects it.
"""

from __future__ import annotations

import math

from .kinematics import play

__all__ = ["grow_sheath", "tail_tension", "insertion_drag", "creep_travel", "slip_insertion"]


def grow_sheath(sheath_length: float, feed_travel: float, pressure: float, dt: float, *,
                p_threshold: float, growth_rate: float, feed_ratio: float,
                rate_factor: float = 1.0) -> tuple[float, bool]:
    """New sheath length (m) after ``dt`` (s) at ``pressure`` (Pa gauge), and whether it stalled.

    ``rate_factor`` scales the growth speed (the seeded step-to-step spread). Stalled means the
    feed leaves room to grow but the pressure is at or below the threshold.
    """
    available = max(feed_ratio * feed_travel, 0.0)
    if available <= sheath_length:
        return available, False                       # the channel pulls the tail back
    speed = growth_rate * max(pressure - p_threshold, 0.0) * rate_factor
    stalled = pressure <= p_threshold and available - sheath_length > 1e-9
    return min(sheath_length + speed * dt, available), stalled


def tail_tension(pressure: float, r_s: float) -> float:
    """Tension in the everting sheath's tail, ``P pi r_s^2 / 2`` (N)."""
    return max(pressure, 0.0) * math.pi * r_s ** 2 / 2.0


def insertion_drag(pressure: float, contact_length: float, r_c: float, tail_mu: float,
                   bend_angle: float = 0.0) -> float:
    """Drag of the tail on the catheter (N): ``mu P 2 pi r_c`` per metre of contact, times the
    capstan factor ``exp(mu |bend_angle|)`` of the bend."""
    return (tail_mu * max(pressure, 0.0) * 2.0 * math.pi * r_c * max(contact_length, 0.0)
            * math.exp(tail_mu * abs(bend_angle)))


def creep_travel(commanded_travel: float, drag: float, grip: float) -> float:
    """Travel (m) the rollers pass to the catheter out of ``commanded_travel`` under ``drag`` (N)."""
    if grip <= 0.0:
        raise ValueError(f"roller grip must be positive, got {grip!r} N")
    return commanded_travel * grip / (grip + max(drag, 0.0))


def slip_insertion(catheter_length: float, insert_travel: float, drag: float,
                   compliance: float) -> float:
    """Realised catheter length after a commanded insertion travel, lagging by up to drag x compliance."""
    return play(catheter_length, insert_travel, drag * compliance)
