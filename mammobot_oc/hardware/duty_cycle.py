"""The low-level duty cycle (paper III-D) as a plan of phases, with the limits enforced.

Growth cycle (``insert_m > 0``), all values from :class:`~mammobot_oc.params.DutyCycleParams`:

1. ``t1`` at ``p_high_abs`` (135 kPa) with the catheter ``+insert_step`` (20 deg) and the active
   channel ``+feed_step`` (10 deg) in tandem;
2. ``t2`` at ``p_low_abs`` (105 kPa) with the catheter ``-retract_step`` (15 deg) to re-align.

A retraction cycle mirrors the motions (catheter -20 then +15 deg, channel -10 deg) with the same
pressure sequence. The tendon and roll move in the phase the command names. A command without
insertion is one steering phase of ``t2`` at ``p_low_abs``. For an insertion request smaller than a
full cycle's net insertion, all three steps are scaled by the same factor, so the cycle's net
insertion equals the request and the 20:15:10 proportions stay.

Limits: the growth steps are scaled down together until every goal of the cycle lies within the
axis limits (the catheter and channel stay in tandem); tendon and roll goals are clipped. With
``limit_policy: refuse`` any such reduction refuses the command instead. Every clip or refusal
is logged with its reason.
"""

from __future__ import annotations

import dataclasses
import logging
import math

from .config import RigConfig
from .errors import CommandRefused
from .executor import AxisAngles, Command

__all__ = ["Phase", "CyclePlan", "plan_cycle", "net_insert_per_cycle_m"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Phase:
    """One phase to run: set ``pressure_abs`` and the ``goals``, then hold for ``duration`` s."""

    name: str
    pressure_abs: float
    duration: float
    goals: AxisAngles


@dataclasses.dataclass(frozen=True)
class CyclePlan:
    phases: tuple[Phase, ...]
    notes: tuple[str, ...]


def net_insert_per_cycle_m(config: RigConfig) -> float:
    """Net catheter insertion of one full growth cycle (m): (insert_step - retract_step) x m/rad."""
    duty = config.duty_cycle
    return (duty.insert_step - duty.retract_step) * config.drive.insert_per_rad


def _limit_note(axis: str, target: float, bound: float) -> str:
    return (f"{axis} goal {math.degrees(target):.2f} deg is beyond its limit "
            f"{math.degrees(bound):.2f} deg")


def plan_cycle(command: Command, start: AxisAngles, config: RigConfig) -> CyclePlan:
    """The phases that realise ``command`` from the goals ``start``, within the limits."""
    duty, drive, policy = config.duty_cycle, config.drive, config.safety.limit_policy
    notes: list[str] = []

    def refuse_or_note(reason: str) -> None:
        if policy == "refuse":
            log.warning("command refused: %s", reason)
            raise CommandRefused(f"command refused: {reason}")
        log.warning("command clipped: %s", reason)
        notes.append(f"clipped: {reason}")

    def clip(axis: str, target: float) -> float:
        ax = config.axis(axis)
        if target > ax.max_angle:
            refuse_or_note(_limit_note(axis, target, ax.max_angle) + "; clipped to the limit")
            return ax.max_angle
        if target < ax.min_angle:
            refuse_or_note(_limit_note(axis, target, ax.min_angle) + "; clipped to the limit")
            return ax.min_angle
        return target

    tendon = start.tendon
    if command.tendon_m:
        if not config.tendon.enabled:
            refuse_or_note("the tendon axis is disabled in the rig configuration; tendon ignored")
        else:
            tendon = clip("tendon", start.tendon + command.tendon_m / drive.tendon_per_rad)
    roll = start.roll
    if command.roll_rad:
        if not config.roll.enabled:
            refuse_or_note("the roll axis is disabled in the rig configuration; roll ignored")
        else:
            roll = clip("roll", start.roll + command.roll_rad)

    if command.insert_m == 0.0:
        phase = Phase("steer", duty.p_low_abs, duty.t2, start.replace(tendon=tendon, roll=roll))
        return CyclePlan((phase,), tuple(notes))

    sign = 1.0 if command.insert_m > 0 else -1.0
    net = net_insert_per_cycle_m(config)
    scale = min(1.0, abs(command.insert_m) / net) if net > 0 else 1.0
    d_in1 = sign * scale * duty.insert_step          # catheter, phase 1
    d_in2 = -sign * scale * duty.retract_step        # catheter, phase 2 (re-alignment)
    d_feed = sign * scale * duty.feed_step           # active channel, phase 1

    # largest fraction s <= 1 of the cycle that keeps every goal within its limits (goals are
    # linear in s, so the end points of each phase suffice)
    s = 1.0
    moves = [("insert", start.insert, d_in1), ("insert", start.insert, d_in1 + d_in2)]
    if config.channel.enabled:
        moves.append(("channel", start.channel, d_feed))
    for axis, g0, d in moves:
        ax = config.axis(axis)
        if d > 0:
            s = min(s, (ax.max_angle - g0) / d)
        elif d < 0:
            s = min(s, (ax.min_angle - g0) / d)
    s = max(0.0, s)
    if s < 1.0:
        which = "growth" if sign > 0 else "retraction"
        refuse_or_note(f"a full {which} cycle would move the catheter/channel beyond their limits "
                       f"(insert {math.degrees(start.insert):.2f} deg in "
                       f"[{math.degrees(config.insert.min_angle):g}, "
                       f"{math.degrees(config.insert.max_angle):g}]); cycle scaled to {s:.3f}")
    d_in1, d_in2, d_feed = s * d_in1, s * d_in2, s * d_feed

    high_tendon = tendon if command.tendon_phase == "high" else start.tendon
    high_roll = roll if command.tendon_phase == "high" else start.roll
    kind = "grow" if sign > 0 else "retract"
    g1 = start.replace(insert=start.insert + d_in1, tendon=high_tendon, roll=high_roll,
                       channel=start.channel + (d_feed if config.channel.enabled else 0.0))
    g2 = g1.replace(insert=g1.insert + d_in2, tendon=tendon, roll=roll)
    phases = (Phase(f"{kind}-high", duty.p_high_abs, duty.t1, g1),
              Phase(f"{kind}-low", duty.p_low_abs, duty.t2, g2))
    return CyclePlan(phases, tuple(notes))
