"""Twin-side perturbation profiles: growth stalls, sheath set-back, parameter spread (all off by default).

All values in SI units (m, s). The twin as shipped grows a perfect staircase: every growth cycle
everts exactly the sheath the active channel fed. A public trace of an earlier MAMMOBOT prototype
shows two things it does not do: the sheath **sets back** 2-3.5 mm in every zig-zag, and growth
**stalls** (one 3.5 s stall in 20 s). These profiles add them to the twin's physics, inside
:meth:`~mammobot_oc.twin.Twin.step` (not as edits of logged numbers), so the executor's reports and
the ground truth stay what the twin did:

- :class:`GrowthStall`: at the start of a growth phase (the pressure rises above the growth
  threshold) the tip stalls with a probability, for a drawn duration of twin time. While stalled the
  tip does not evert (growth speed x ``residual``) and the active channel's rollers slip on the
  sheath material, so the feed of a stalled phase (all but ``residual`` of it) is lost for good.
  Source: the trace (duration 3.5 s, one in ten cycles of 2 s); the slip of the feed is an
  assumption (the trace shows the stall, not where the fed material goes).
- :class:`SheathSetback`: when the pressure falls to or below the threshold (the low-pressure phase
  of each zig-zag) the tip inverts back by a drawn length (uniform in ``mean +- spread``) over
  ``duration`` s. The material goes back into the channel, not lost: the next high phase re-everts
  it as far as the growth speed allows in ``t1``. Source: the trace (2-3.5 mm per zig-zag); the
  speed of the set-back is an assumption.
- :class:`ParameterSpread`: per run, multiplicative log-normal factors (mean 1) on the friction
  coefficients (``tendon.mu``, ``axial.tail_mu``) and on the roller grip (``axial.roller_grip``,
  i.e. the insertion creep), and an additive Gaussian change of the tendon backlash
  (``tendon.backlash``), each clipped to the parameter's bounds. Source: assumptions over
  PHYSICS.md's ranges (the trace does not show them); :data:`~mammobot_oc.twin.PARAM_RANGES`
  spans the same parameters for the Monte-Carlo sampler, these spreads act on top of whatever set
  the twin is given (sampled or not).

Randomness: each effect has its own stream of the twin's seed (:func:`perturbation_rng`), so turning
one profile on never changes the draws of another, and with every profile off the twin draws
nothing more than before (bit-identical runs).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..params.perturbations import (STREAMS, GrowthStall, ParameterSpread, SheathSetback,
                                    TwinPerturbations, perturbation_rng)

__all__ = ["GrowthStall", "SheathSetback", "ParameterSpread", "TwinPerturbations",
           "perturbation_rng", "spread_params", "STREAMS"]


def _lognormal_factor(rng: np.random.Generator, cv: float) -> float:
    sigma = math.sqrt(math.log1p(cv ** 2))
    return math.exp(rng.normal(0.0, sigma) - sigma ** 2 / 2.0)       # mean 1, CV cv


def _clip_to_bounds(params, dotted: str, value: float) -> float:
    group, _, name = dotted.partition(".")
    field = {f.name: f for f in dataclasses.fields(getattr(params, group))}[name]
    lo, hi = field.metadata["bounds"]
    if field.metadata.get("open_lower"):
        lo = math.nextafter(lo, math.inf)
    return min(max(value, lo), hi)


def spread_params(params, spread: ParameterSpread, seed: int | np.random.Generator):
    """``params`` (a :class:`~mammobot_oc.twin.TwinParams`) with the spread of one run drawn.

    Draws in a fixed order (friction of the tendon, of the tail, roller grip, backlash) whatever is
    on, so one seed gives one set; with the spread off, ``params`` itself is returned.
    """
    if not spread.active:
        return params
    rng = seed if isinstance(seed, np.random.Generator) else perturbation_rng(seed, "spread")
    draws = {"tendon.mu": _lognormal_factor(rng, spread.friction_cv),
             "axial.tail_mu": _lognormal_factor(rng, spread.friction_cv),
             "axial.roller_grip": _lognormal_factor(rng, spread.creep_cv)}
    backlash_change = rng.normal(0.0, spread.backlash) if spread.backlash > 0 else 0.0
    values = {name: _clip_to_bounds(params, name, params.value(name) * factor)
              for name, factor in draws.items()}
    values["tendon.backlash"] = _clip_to_bounds(params, "tendon.backlash",
                                                params.value("tendon.backlash") + backlash_change)
    return params.with_values(values)
