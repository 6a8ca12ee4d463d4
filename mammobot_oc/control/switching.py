"""The paper's switching controller (II-F, III-E) and the open-loop model-based controllers of Fig. 6.

One decision per duty cycle, all in SI:

1. **Active alignment first** (III-E): if the catheter-tip to sheath-tip distance exceeds
   ``align_threshold`` (6 mm), the catheter alone is inserted or retracted at the low pressure
   (``Command(mode="align")``) by the signed lead, at most one cycle's alignment travel.
2. **Configurations** (II-F): ``(l, kappa)`` of the measured catheter tip and ``(l*, kappa*)`` of
   the target by the inverse CC map (eq. 17, consistent form); ``l_t0*`` from the identified
   model's inverse at ``(l*, kappa*)`` and the observation pressure; the actuator-space errors
   ``e_l = l* - l`` and ``e_t = d* - d`` with ``d* = l* - l_t0*`` the target drive displacement and
   ``d`` the executor's present tendon travel (the "current actuator value" of III-E).
   Without a valid observation the controller holds, except from the retracted start: while the
   executor's catheter length estimate is below ``blind_growth`` (10 mm) the tip is still in the
   channel, unseen by the cameras, and it grows one cycle (mode ``blind-grow``).
3. **Modes** (eq. 19 and III-E's text): ``insert`` (insertion only, ``e_l``) while
   ``|e_l| > epsilon_l``; else ``deflect`` (tendon only, ``e_t``) while ``|e_t| > epsilon_t0``;
   else ``proportional``: ``u = K_p [x* - x, y* - y]`` (eq. 18).

Eq. (18) names no pairing of the inputs with the errors. Here the insertion moves with the error
along the insertion axis (``Delta l = K_p (y* - y)``) and the tendon with the lateral error
(``Delta d = K_p (x* - x)``): near the paper's lengths the tendon moves the tip mostly sideways
(about 5.6 mm of x per mm of pull at 60 mm on the identified M2) and insertion mostly along ``y``,
so this pairing is the one whose loop gain is positive on both axes (checked in the tests).

Variants (``controllers/switching.yaml``):

- ``paper``: exactly the three modes as printed. The proportional stage moves the tendon, which can
  re-open the deflection test, and deflection then puts the model's value back: chatter.
- ``latched`` (the default controller ``switching``): once in the proportional stage it stays there
  until ``|e_l|`` exceeds ``epsilon_l`` again (the deflection test is not re-checked), and within
  ``deadband`` of the target it holds.
- ``carry_offset`` (on for ``switching``): along a path (a target reached from the previous one,
  not from the retracted start) the deflection mode aims at the model's ``d*`` plus the tendon
  offset ``d - d*`` the proportional stage left at the previous target. Without it each new
  waypoint's deflection puts the model's bare value back, undoing the correction: on the duct
  phantom's branch A the tip swung up to 5.7 mm past the outer wall (3 entries); with it 0.1 mm.
- ``open-loop`` (Fig. 6's model-based controllers, kinematics K2 or mechanics M2): modes 1-2 only,
  with fine thresholds, then ``settled`` (hold): whatever offset the model leaves stays.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..hardware.executor import Command
from ..params import ParamSet, load_yaml_mapping, param, short_repr
from .base import ControlError, Decision, Target
from .model import ControlModel, catheter_lead, cc_config

__all__ = ["SwitchingSettings", "SwitchingController", "VARIANTS", "load_switching_settings"]

VARIANTS = ("paper", "latched", "open-loop")


@dataclasses.dataclass(frozen=True)
class SwitchingSettings(ParamSet):
    """Gains and thresholds of the switching controller (values with units in YAML)."""

    kind = "switching controller settings"

    variant: Literal["paper", "latched", "open-loop"] = param(
        "latched", "1", "paper (as printed) | latched (the default) | open-loop (Fig. 6)")
    model: str = param("M2", "1", "registered model whose inverse gives l_t0*")
    epsilon_l: float = param(5e-3, "m", "insertion-mode threshold on |l* - l|", bounds=(0.0, 1.0),
                             source="paper III-E", edge_unit="mm")
    epsilon_t0: float = param(0.5e-3, "m", "deflection-mode threshold on |d* - d|",
                              bounds=(0.0, 1.0), source="paper III-E", edge_unit="mm")
    k_p: float = param(0.14, "1", "proportional gain of eq. (18), m per m", bounds=(0.0, 10.0),
                       source="paper III-E")
    align_threshold: float = param(6e-3, "m", "catheter-sheath tip distance starting alignment",
                                   bounds=(0.0, 1.0), open_lower=True, source="paper III-E",
                                   edge_unit="mm")
    deadband: float = param(0.0, "m", "hold when the tip is this close to the target (0: never)",
                            bounds=(0.0, 0.05), edge_unit="mm")
    tendon_phase: Literal["high", "low"] = param("low", "1", "duty-cycle phase the tendon moves "
                                                 "in during a growth cycle")
    blind_growth: float = param(10e-3, "m", "without a valid observation, grow while the "
                                "executor's catheter length estimate is below this (the tip is "
                                "still inside the channel, unseen, at the retracted start)",
                                bounds=(0.0, 0.2), edge_unit="mm")
    carry_offset: bool = param(False, "1", "on a path (a target reached from the previous one, "
                               "not from the retracted start) the deflection mode aims at the "
                               "model's value plus the tendon offset the proportional stage left "
                               "at the previous target, not at the model's bare value")


def load_switching_settings(path, section: str) -> SwitchingSettings:
    """The settings of ``section`` (a controller name) in a ``switching.yaml``."""
    data = load_yaml_mapping(path)
    if section not in data:
        raise ControlError(f"{path}: no controller section {section!r} (sections: "
                           f"{', '.join(short_repr(k) for k in data)})")
    return SwitchingSettings.from_dict(data[section] or {}, source=f"{path}: {section}")


def _clip(value: float, bound: float) -> float:
    return float(min(max(value, -bound), bound))


class SwitchingController:
    """The switching controller on an identified :class:`ControlModel`.

    Parameters
    ----------
    model : ControlModel
        The identified model (its pressure should be the one observations are taken at).
    settings : SwitchingSettings
    name : str
        The name shown in logs (``switching``, ``switching-paper``, ``open-loop-mechanics`` ...).
    """

    log_fields = ("l_m", "kappa_per_m", "l_star_m", "kappa_star_per_m", "l_t0_star_m",
                  "d_star_m", "d_m", "e_l_m", "e_t_m", "lead_m", "latched", "d_offset_m")

    def __init__(self, model: ControlModel, settings: SwitchingSettings | None = None, *,
                 name: str = "switching"):
        self.model = model
        self.settings = SwitchingSettings() if settings is None else settings
        self.name = name
        self.limits = None
        self._latched = False
        self._target_index = None
        self._offset = 0.0          # tendon offset carried along a path (carry_offset)
        self._model_d_star = None   # the model's d* of the present target

    def describe(self) -> dict:
        return {"name": self.name, "settings": self.settings.to_dict(),
                "model": self.model.describe()}

    def reset(self, report, limits) -> None:
        self.limits = limits
        self._latched = False
        self._target_index = None
        continuing = (report is not None and self._model_d_star is not None
                      and float(report.catheter_length_m) >= self.settings.blind_growth)
        if self.settings.carry_offset and continuing:
            # what the proportional stage corrected at the previous target stays corrected
            self._offset = float(report.tendon_travel_m) - self._model_d_star
        else:
            self._offset = 0.0
        self._model_d_star = None

    # ------------------------------------------------------------------ the law
    def step(self, observation, target: Target, report) -> Decision:
        if self.limits is None:
            raise ControlError(f"{self.name}: step() before reset(report, limits)")
        s, lim = self.settings, self.limits
        if target.index != self._target_index:
            self._latched = False
            self._target_index = target.index
        info: dict[str, Any] = {"latched": self._latched}
        if not observation.valid:
            if float(report.catheter_length_m) < s.blind_growth:
                # from the retracted start the tip is unseen until it leaves the channel
                return Decision(Command(mode="grow", insert_m=lim.insert_per_cycle_m,
                                        tendon_phase=s.tendon_phase), "blind-grow", None, info)
            return Decision(Command(), "no-feedback", None, info)

        tip = np.asarray(observation.catheter_tip, float)
        lead = catheter_lead(observation)
        info["lead_m"] = lead
        d = float(report.tendon_travel_m)
        info["d_m"] = d
        distance = observation.tip_distance_m
        if math.isfinite(distance) and distance > s.align_threshold and math.isfinite(lead):
            move = _clip(-lead, lim.align_per_cycle_m)
            return Decision(Command(mode="align", insert_m=move), "align", None, info)

        x, y = float(tip[0]), float(tip[1])
        xs, ys = float(target.position[0]), float(target.position[1])
        l, kappa = cc_config(x, y)
        l_star, kappa_star = cc_config(xs, ys)
        lo, hi = lim.catheter_length_range_m
        l_star = min(max(l_star, lo), hi)
        d_star = self.model.tendon_displacement(l_star, kappa_star)
        t_lo, t_hi = lim.tendon_range_m
        self._model_d_star = min(max(d_star, t_lo), t_hi)
        d_star = min(max(d_star + self._offset, t_lo), t_hi)
        info["d_offset_m"] = self._offset
        e_l, e_t = l_star - l, d_star - d
        info.update(l_m=l, kappa_per_m=kappa, l_star_m=l_star, kappa_star_per_m=kappa_star,
                    l_t0_star_m=l_star - d_star, d_star_m=d_star, e_l_m=e_l, e_t_m=e_t)
        error = math.hypot(xs - x, ys - y)

        if abs(e_l) > s.epsilon_l:
            self._latched = False
            mode = "insert"
        elif s.variant == "latched" and self._latched:
            mode = "proportional"
        elif abs(e_t) > s.epsilon_t0:
            mode = "deflect"
        elif s.variant == "open-loop":
            mode = "settled"
        else:
            mode = "proportional"
            self._latched = s.variant == "latched"
        info["latched"] = self._latched

        if mode in ("proportional", "settled") and error <= s.deadband:
            return Decision(Command(), "hold" if mode == "proportional" else mode, tip, info)
        if mode == "settled":
            return Decision(Command(), "settled", tip, info)
        if mode == "insert":
            du_l, du_t = e_l, 0.0
        elif mode == "deflect":
            du_l, du_t = 0.0, e_t
        else:                      # eq. (18): insertion with the y error, tendon with the x error
            du_l, du_t = s.k_p * (ys - y), s.k_p * (xs - x)
        command, limited = self._command(du_l, du_t, d, report)
        if limited:
            info["saturated"] = "|".join(limited)
        if command.mode == "hold":
            # beyond the envelope: hold in mode "saturated" (the runner's saturation rule);
            # a request too small to move is a plain hold
            return Decision(command, "saturated" if limited else "hold", tip, info)
        predicted = self.model.tip(l + command.insert_m, d + command.tendon_m)
        return Decision(command, mode, predicted, info)

    def _command(self, du_l: float, du_t: float, d: float, report) -> tuple[Command, list]:
        """One cycle's command within the per-cycle capacities and the absolute ranges.

        Returns the command and the axes whose request was cut by an absolute range.
        """
        lim, limited = self.limits, []
        insert = _clip(du_l, lim.insert_per_cycle_m)
        i_lo, i_hi = lim.insert_travel_range_m
        travel = float(report.insert_travel_m)
        room = insert
        if insert > 0:
            room = min(insert, max(i_hi - travel, 0.0))
        elif insert < 0:
            room = max(insert, min(i_lo - travel, 0.0), -max(float(report.catheter_length_m), 0.0))
        if abs(room) < abs(insert) - 1e-9:
            limited.append("insert")
        insert = room
        t_lo, t_hi = lim.tendon_range_m
        tendon = _clip(du_t, lim.tendon_per_cycle_m)
        clipped = min(max(d + tendon, t_lo), t_hi) - d
        if abs(clipped) < abs(tendon) - 1e-9:
            limited.append("tendon")
        tendon = clipped
        if abs(tendon) < 1e-6:
            tendon = 0.0
        if abs(insert) < 1e-6:
            insert = 0.0
        if insert != 0.0:
            return Command(mode="grow", insert_m=insert, tendon_m=tendon,
                           tendon_phase=self.settings.tendon_phase), limited
        if tendon != 0.0:
            return Command(mode="steer", tendon_m=tendon), limited
        return Command(), limited
