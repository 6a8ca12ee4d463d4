"""The low-level duty cycle (paper III-D) as a plan of phases, with the limits enforced.

Growth cycle (``Command("grow", insert_m > 0)``), all values from
:class:`~mammobot_oc.params.DutyCycleParams`:

1. ``t1`` at ``p_high_abs`` (135 kPa) with the catheter ``+insert_step`` (20 deg) and the active
   channel ``+feed_step`` (10 deg) in tandem;
2. ``t2`` at ``p_low_abs`` (105 kPa) with the catheter ``-retract_step`` (15 deg) to re-align.

A retraction cycle (``insert_m < 0``) mirrors the motions (catheter -20 then +15 deg, channel
-10 deg) with the same pressure sequence. The tendon and roll move in the phase the command names.
For a request smaller than a full cycle's net insertion all three steps are scaled by the same
factor, so the net insertion equals the request and the 20:15:10 proportions stay; a larger
request is clipped to one cycle (flagged ``"insert"``).

``align`` is one phase of ``t2`` at ``p_low_abs`` moving the catheter alone (active alignment), at
most one ``insert_step``; ``steer`` one such phase moving the tendon and roll; ``hold`` one such
phase moving nothing, the pressure kept.

Limits: growth steps are scaled down together until every goal of the cycle lies within the axis
limits; a retraction cycle never sets the catheter below its zero pose (the channel stops the
catheter at the base) and ends there if the request passes it (``catheter_length``); tendon moves are clipped to what the servo travels in
one phase and to its range, roll to its range. With ``limit_policy: refuse`` any such reduction
refuses the command instead. Every clip or refusal is logged with its reason and the axis is named
in :attr:`CyclePlan.saturated`.
"""

from __future__ import annotations

import dataclasses
import logging
import math

from .config import RigConfig
from .errors import CommandRefused
from .executor import ActuatorLimits, AxisAngles, Command

__all__ = ["Phase", "CyclePlan", "plan_cycle", "plan_home", "net_insert_per_cycle_m", "actuator_limits",
           "axis_speed"]

log = logging.getLogger(__name__)

#: MX-64AR no-load speed at 12 V (e-manual): the speed of a move with speed register 0 (rpm).
_MX64_MAX_RPM = 63.0
#: Relative slack on limits for float rounding of planned steps (a request computed as exactly the
#: limit must not be flagged).
_REL_TOL = 1e-9


@dataclasses.dataclass(frozen=True)
class Phase:
    """One phase to run: set ``pressure_abs`` (``None``: keep it) and the ``goals``, hold ``duration`` s."""

    name: str
    pressure_abs: float | None
    duration: float
    goals: AxisAngles


@dataclasses.dataclass(frozen=True)
class CyclePlan:
    """The phases of one command, the notes of every clip, and the axes that hit a limit."""

    phases: tuple[Phase, ...]
    notes: tuple[str, ...]
    saturated: tuple[str, ...] = ()


def net_insert_per_cycle_m(config: RigConfig) -> float:
    """Net catheter insertion of one full growth cycle (m): (insert_step - retract_step) x m/rad."""
    duty = config.duty_cycle
    return (duty.insert_step - duty.retract_step) * config.drive.insert_per_rad


def axis_speed(config: RigConfig, axis: str) -> float:
    """Speed of the axis's position moves (rad/s); speed 0 is the MX-64AR's no-load maximum."""
    speed = config.axis(axis).speed
    return speed if speed > 0 else _MX64_MAX_RPM * 2 * math.pi / 60


def _align_per_cycle_m(config: RigConfig) -> float:
    # one catheter step of the duty cycle, and never more than the servo turns in the phase
    duty, drive = config.duty_cycle, config.drive
    return min(duty.insert_step, axis_speed(config, "insert") * duty.t2) * drive.insert_per_rad


def _tendon_per_cycle_m(config: RigConfig) -> float:
    # what the spool turns in the shorter phase: a larger pull would still be moving at the phase's end
    duty = config.duty_cycle
    return axis_speed(config, "tendon") * min(duty.t1, duty.t2) * config.drive.tendon_per_rad


def actuator_limits(config: RigConfig) -> ActuatorLimits:
    """The envelope of the rig configuration, in the controller's terms (SI, gauge pressures)."""
    drive, duty = config.drive, config.duty_cycle
    ins, ten = config.insert, config.tendon
    insert_range = (ins.min_angle * drive.insert_per_rad, ins.max_angle * drive.insert_per_rad)
    return ActuatorLimits(
        insert_per_cycle_m=net_insert_per_cycle_m(config),
        align_per_cycle_m=_align_per_cycle_m(config),
        tendon_per_cycle_m=_tendon_per_cycle_m(config) if ten.enabled else 0.0,
        insert_travel_range_m=insert_range,
        # the channel stops the catheter at the base (length 0); the estimate is the travel
        catheter_length_range_m=(0.0, max(insert_range[1], 0.0)),
        tendon_range_m=((ten.min_angle * drive.tendon_per_rad, ten.max_angle * drive.tendon_per_rad)
                        if ten.enabled else (0.0, 0.0)),
        roll_range_rad=((config.roll.min_angle, config.roll.max_angle) if config.roll.enabled
                        else (0.0, 0.0)),
        cycle_duration_s=duty.t1 + duty.t2,
        pressure_high_pa=duty.p_high_gauge, pressure_low_pa=duty.p_low_gauge)


def _limit_note(axis: str, target: float, bound: float) -> str:
    return (f"{axis} goal {math.degrees(target):.2f} deg is beyond its limit "
            f"{math.degrees(bound):.2f} deg")


class _Planner:
    """Collects the notes and flags of one plan under the configured limit policy."""

    def __init__(self, config: RigConfig):
        self.config = config
        self.notes: list[str] = []
        self.saturated: list[str] = []

    def limit(self, axis: str, reason: str) -> None:
        if self.config.safety.limit_policy == "refuse":
            log.warning("command refused: %s", reason)
            raise CommandRefused(f"command refused: {reason}")
        log.warning("command clipped: %s", reason)
        self.notes.append(f"clipped: {reason}")
        if axis not in self.saturated:
            self.saturated.append(axis)

    def clip(self, axis: str, target: float, flag: str | None = None, lo: float | None = None) -> float:
        ax = self.config.axis(axis)
        lo = ax.min_angle if lo is None else lo
        if target > ax.max_angle:
            self.limit(flag or axis, _limit_note(axis, target, ax.max_angle) + "; clipped to the limit")
            return ax.max_angle
        if target < lo:
            self.limit(flag or axis, _limit_note(axis, target, lo) + "; clipped to the limit")
            return lo
        return target

    def tendon_roll(self, command: Command, start: AxisAngles, phase_s: float) -> tuple[float, float]:
        cfg = self.config
        tendon = start.tendon
        if command.tendon_m:
            if not cfg.tendon.enabled:
                self.limit("tendon", "the tendon axis is disabled in the rig configuration; tendon ignored")
            else:
                pull = command.tendon_m
                per_phase = axis_speed(cfg, "tendon") * phase_s * cfg.drive.tendon_per_rad
                if abs(pull) > per_phase * (1 + _REL_TOL):
                    self.limit("tendon", f"tendon move {pull * 1e3:.3f} mm is more than the servo travels "
                                         f"in one {phase_s:g} s phase ({per_phase * 1e3:.3f} mm); clipped")
                    pull = math.copysign(per_phase, pull)
                tendon = self.clip("tendon", start.tendon + pull / cfg.drive.tendon_per_rad)
        roll = start.roll
        if command.roll_rad:
            if not cfg.roll.enabled:
                self.limit("roll", "the roll axis is disabled in the rig configuration; roll ignored")
            else:
                roll = self.clip("roll", start.roll + command.roll_rad)
        return tendon, roll

    def plan(self, phases) -> CyclePlan:
        return CyclePlan(tuple(phases), tuple(self.notes), tuple(self.saturated))


def plan_cycle(command: Command, start: AxisAngles, config: RigConfig) -> CyclePlan:
    """The phases that realise ``command`` from the goals ``start``, within the limits."""
    duty, drive = config.duty_cycle, config.drive
    planner = _Planner(config)

    if command.mode == "hold":
        return planner.plan([Phase("hold", None, duty.t2, start)])

    if command.mode == "steer":
        tendon, roll = planner.tendon_roll(command, start, duty.t2)
        return planner.plan([Phase("steer", duty.p_low_abs, duty.t2, start.replace(tendon=tendon, roll=roll))])

    if command.mode == "align":
        tendon, roll = planner.tendon_roll(command, start, duty.t2)
        move = command.insert_m
        most = _align_per_cycle_m(config)
        if abs(move) > most * (1 + _REL_TOL):
            planner.limit("insert", f"catheter-only move {move * 1e3:.3f} mm is more than one alignment "
                                    f"step ({most * 1e3:.3f} mm); clipped")
            move = math.copysign(most, move)
        insert = start.insert
        if move:
            target = start.insert + move / drive.insert_per_rad
            # below the zero pose the channel stops the catheter: the length would go negative
            if target < 0.0 <= start.insert:
                planner.limit("catheter_length", f"catheter retraction to {target * drive.insert_per_rad * 1e3:.3f} "
                                                 "mm of travel would pass the zero length (the channel "
                                                 "stops the catheter); clipped to 0")
                target = 0.0
            insert = planner.clip("insert", target)
        return planner.plan([Phase("align", duty.p_low_abs, duty.t2,
                                   start.replace(insert=insert, tendon=tendon, roll=roll))])

    # grow: one growth or retraction duty cycle
    high_phase_s = duty.t1 if command.tendon_phase == "high" else duty.t2
    tendon, roll = planner.tendon_roll(command, start, high_phase_s)
    sign = 1.0 if command.insert_m > 0 else -1.0
    net = net_insert_per_cycle_m(config)
    if abs(command.insert_m) > net * (1 + _REL_TOL):
        planner.limit("insert", f"insertion {command.insert_m * 1e3:.3f} mm is more than one duty cycle "
                                f"moves ({net * 1e3:.3f} mm); clipped to one cycle")
    scale = min(1.0, abs(command.insert_m) / net) if net > 0 else 1.0
    d_in1 = sign * scale * duty.insert_step          # catheter, phase 1
    d_in2 = -sign * scale * duty.retract_step        # catheter, phase 2 (re-alignment)
    d_feed = sign * scale * duty.feed_step           # active channel, phase 1

    # largest fraction s <= 1 of the cycle that keeps every goal within its limits (goals are
    # linear in s, so the end points of each phase suffice)
    def fraction(moves):
        s = 1.0
        for g0, d, lo, hi in moves:
            if d > 0:
                s = min(s, (hi - g0) / d)
            elif d < 0:
                s = min(s, (lo - g0) / d)
        return max(0.0, s)

    ins, chan = config.insert, config.channel
    # a retraction from at or above the zero pose stops at zero (below), within the range
    stops_at_zero = sign < 0 and start.insert >= 0.0 >= ins.min_angle
    insert_lo = -math.inf if stops_at_zero else ins.min_angle
    moves = [(start.insert, d_in1, insert_lo, ins.max_angle),
             (start.insert, d_in1 + d_in2, insert_lo, ins.max_angle)]
    if chan.enabled:
        moves.append((start.channel, d_feed, chan.min_angle, chan.max_angle))
    s = fraction(moves)
    if s < 1.0 - _REL_TOL:          # (a shortfall of float rounding is applied, not flagged)
        which = "growth" if sign > 0 else "retraction"
        at = [f"insert {math.degrees(start.insert):.2f} deg in "
              f"[{math.degrees(ins.min_angle):g}, {math.degrees(ins.max_angle):g}]"]
        if chan.enabled:
            at.append(f"channel {math.degrees(start.channel):.2f} deg in "
                      f"[{math.degrees(chan.min_angle):g}, {math.degrees(chan.max_angle):g}]")
        planner.limit("insert", f"a {which} cycle would move the catheter/channel beyond their limits "
                                f"({'; '.join(at)}); cycle scaled to {s:.3f}")
    d_in1, d_in2, d_feed = s * d_in1, s * d_in2, s * d_feed
    insert_high, insert_low = start.insert + d_in1, start.insert + d_in1 + d_in2
    if stops_at_zero:
        # the channel stops the catheter at the base: no goal below the zero pose (travel past it
        # would only slip the rollers, and the re-advance of phase 2 would then lengthen the
        # catheter); the cycle ends at zero if the request passes it
        if insert_low < 0.0:
            planner.limit("catheter_length", f"a retraction cycle would retract the catheter past its zero "
                                             f"length (insert {math.degrees(start.insert):.2f} deg, cycle "
                                             f"{math.degrees(d_in1 + d_in2):.2f} deg); it ends at zero")
        insert_high, insert_low = max(insert_high, 0.0), max(insert_low, 0.0)

    high_tendon = tendon if command.tendon_phase == "high" else start.tendon
    high_roll = roll if command.tendon_phase == "high" else start.roll
    kind = "grow" if sign > 0 else "retract"
    g1 = start.replace(insert=insert_high, tendon=high_tendon, roll=high_roll,
                       channel=start.channel + (d_feed if chan.enabled else 0.0))
    g2 = g1.replace(insert=insert_low, tendon=tendon, roll=roll)
    return planner.plan([Phase(f"{kind}-high", duty.p_high_abs, duty.t1, g1),
                         Phase(f"{kind}-low", duty.p_low_abs, duty.t2, g2)])


def _move_time(config: RigConfig, start: AxisAngles, goal: AxisAngles, axes) -> float:
    return max((abs(getattr(goal, a) - getattr(start, a)) / axis_speed(config, a)
                for a in axes if config.axis(a).enabled), default=0.0)


def plan_home(start: AxisAngles, config: RigConfig) -> CyclePlan:
    """The phases back to the retracted start (the zero pose) at the low pressure.

    First the tendon and roll return (the catheter straightens inside the sheath), then the
    catheter and the active channel retract together (the channel pulls the sheath's tail back,
    inverting it). Each phase lasts the slowest axis's move at its speed, with 10 % margin,
    plus ``t2`` to settle.
    """
    duty = config.duty_cycle
    zero = AxisAngles()
    straight = start.replace(tendon=0.0, roll=0.0)
    t_steer = 1.1 * _move_time(config, start, straight, ("tendon", "roll")) + duty.t2
    t_retract = 1.1 * _move_time(config, straight, zero, ("insert", "channel")) + duty.t2
    return CyclePlan((Phase("home-steer", duty.p_low_abs, t_steer, straight),
                      Phase("home-retract", duty.p_low_abs, t_retract, zero)), ())
