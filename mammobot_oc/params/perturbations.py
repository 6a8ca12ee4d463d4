"""Settings of the perturbation profiles of the twin (all off by default); SI units.

The profiles' physics and sources are in :mod:`mammobot_oc.twin.perturbations` (where the twin
uses these settings); the settings live here, in the params layer, so that reading a perturbation
file (the rig layer's :func:`~mammobot_oc.rig.load_perturbations`) does not import the twin.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .base import ParamSet, param

__all__ = ["GrowthStall", "SheathSetback", "ParameterSpread", "TwinPerturbations",
           "perturbation_rng", "STREAMS"]

#: Stream numbers of the perturbations' random generators (with the seed: ``default_rng([seed,
#: stream])``); the twin's own growth-rate spread keeps ``default_rng(seed)``.
STREAMS = {"spread": 0x5EED01, "stall": 0x5EED02, "setback": 0x5EED03, "observer": 0x5EED04}


def perturbation_rng(seed: int, stream: str) -> np.random.Generator:
    """The generator of one perturbation ``stream`` (:data:`STREAMS`) for ``seed``."""
    return np.random.default_rng([int(seed), STREAMS[stream]])


@dataclasses.dataclass(frozen=True)
class GrowthStall(ParamSet):
    """Growth stalls: a growth phase everts (almost) nothing, with a probability and a duration."""

    kind = "growth stall perturbation"

    probability: float = param(0.0, "1", "probability that a growth phase starts a stall (0: off)",
                               bounds=(0.0, 1.0),
                               source="prototype trace: one stall in 20 s (ten 2 s cycles): 0.1")
    duration: tuple[float, float] = param((3.5, 3.5), "s", "stall duration [min, max], drawn uniformly",
                                          bounds=(0.0, 60.0), ordered=True,
                                          source="prototype trace: 3.5 s")
    residual: float = param(0.0, "1", "fraction of growth speed and of the feed kept while stalled",
                            bounds=(0.0, 1.0), source="assumption: 0 (no eversion)")

    @property
    def active(self) -> bool:
        return self.probability > 0.0 and self.duration[1] > 0.0


@dataclasses.dataclass(frozen=True)
class SheathSetback(ParamSet):
    """Sheath set-back: the tip inverts back in the low-pressure phase of every zig-zag."""

    kind = "sheath set-back perturbation"

    mean: float = param(0.0, "m", "set-back per zig-zag, mean (0: off)", bounds=(0.0, 0.02),
                        edge_unit="mm", source="prototype trace: 2-3.5 mm, mean 2.75 mm")
    spread: float = param(0.0, "m", "half-width of the uniform spread around the mean",
                          bounds=(0.0, 0.02), edge_unit="mm",
                          source="prototype trace: +-0.75 mm")
    duration: float = param(0.5, "s", "time over which the set-back happens after the pressure drop",
                            bounds=(0.0, 10.0), open_lower=True, edge_unit="s",
                            source="assumption: within the first half of a 1 s low phase")
    max_fraction: float = param(0.8, "1", "largest set-back (mean + spread) as a fraction of what "
                                "the growth phase before the drop could evert; a twin drawn slower "
                                "sets back proportionally less", bounds=(0.0, 1.0), open_lower=True,
                                source="assumption: the traced prototype re-everted its set-back")

    def check_consistency(self) -> list[str]:
        if self.spread > self.mean:
            return [f"set-back spread {self.spread * 1e3:.4g} mm must not exceed its mean "
                    f"{self.mean * 1e3:.4g} mm (a set-back is never negative)"]
        return []

    @property
    def active(self) -> bool:
        return self.mean > 0.0


@dataclasses.dataclass(frozen=True)
class ParameterSpread(ParamSet):
    """Per-run spread of friction, creep and tendon backlash over the twin's parameters."""

    kind = "parameter spread perturbation"

    friction_cv: float = param(0.0, "1", "relative spread (CV) of tendon.mu and axial.tail_mu, "
                               "log-normal, mean 1 (0: off)", bounds=(0.0, 2.0),
                               source="assumption: PHYSICS mu 0.05-0.3")
    creep_cv: float = param(0.0, "1", "relative spread (CV) of axial.roller_grip (insertion creep), "
                            "log-normal, mean 1 (0: off)", bounds=(0.0, 2.0),
                            source="assumption: PARAM_RANGES roller_grip 5-30 N")
    backlash: float = param(0.0, "m", "standard deviation of an additive change of tendon.backlash, "
                            "clipped at 0 (0: off)", bounds=(0.0, 1e-3), edge_unit="mm",
                            source="assumption: PHYSICS backlash 0-0.3 mm")

    @property
    def active(self) -> bool:
        return self.friction_cv > 0.0 or self.creep_cv > 0.0 or self.backlash > 0.0


@dataclasses.dataclass(frozen=True)
class TwinPerturbations(ParamSet):
    """The twin-side profiles together (each off by default)."""

    kind = "twin perturbations"

    stall: GrowthStall = dataclasses.field(default_factory=GrowthStall)
    setback: SheathSetback = dataclasses.field(default_factory=SheathSetback)
    spread: ParameterSpread = dataclasses.field(default_factory=ParameterSpread)

    @property
    def active(self) -> bool:
        """Whether any twin-side profile is on."""
        return self.stall.active or self.setback.active or self.spread.active
