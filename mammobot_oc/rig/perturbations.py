"""Perturbation profiles of a simulated rig: the twin's (stalls, set-back, spread) and the observer's.

One settings type, :class:`Perturbations` (a :class:`~mammobot_oc.params.ParamSet`; every profile
off by default), read from one YAML file by :func:`load_perturbations` and handed to
:func:`~mammobot_oc.rig.load_rig` (``perturbations=``)::

    stall:    {probability: 0.1, duration: [3.5 s, 3.5 s]}   # growth stalls (twin)
    setback:  {mean: 2.75 mm, spread: 0.75 mm}               # sheath set-back per zig-zag (twin)
    spread:   {friction_cv: 0.3, creep_cv: 0.3, backlash: 0.05 mm}   # per-run parameter spread (twin)
    observer: {noise: 0.2 mm, dropout: 0.05, burst: 1 s}      # vision noise, marker dropouts

The twin-side part (:class:`~mammobot_oc.twin.perturbations.TwinPerturbations`) acts inside the
twin's physics; see :mod:`mammobot_oc.twin.perturbations` for each profile's source. The
observer-side part is :class:`PerturbedObserver`, a wrapper around any rig observer (the truth
observer and the vision observer alike): it adds Gaussian noise to the tips it is handed and drops
markers in bursts (a two-state Markov chain per tip: ``dropout`` is the long-run fraction of
observations without that tip, ``burst`` the mean length of a dropout in observations). Every
random draw comes from the rig's seed, each effect on its own stream, so the same seed gives the
same run. The shipped profile (the values the bench runs with, each with its source) is
``controllers/perturbations.yaml`` (``load_perturbations("shipped")``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Literal

import numpy as np

from ..params import ParamError, ParamSet, load_settings, param
from ..params.perturbations import (GrowthStall, ParameterSpread, SheathSetback, TwinPerturbations,
                                  perturbation_rng)
from ..vision.observation import Observation
from .errors import RigError

__all__ = ["Perturbations", "ObserverPerturbations", "PerturbedObserver", "load_perturbations",
           "PERTURBATIONS_FILE"]

#: The shipped example profile (a package resource): the values the bench runs with. It sits beside
#: ``controllers/bench.yaml`` (what it is for), not in ``hardware/rigs/``, where every YAML file is a rig.
PERTURBATIONS_FILE = "controllers/perturbations.yaml"

DropoutTips = Literal["both", "catheter", "sheath"]


@dataclasses.dataclass(frozen=True)
class ObserverPerturbations(ParamSet):
    """Vision noise and marker dropouts at the observer (off by default)."""

    kind = "observer perturbations"

    noise: float = param(0.0, "m", "Gaussian noise on each coordinate of each seen tip (0: off)",
                         bounds=(0.0, 0.02), edge_unit="mm",
                         source="assumption: the stereo tracker's scatter on vision-sim is about "
                                "0.1-0.3 mm")
    dropout: float = param(0.0, "1", "long-run fraction of observations in which a tip is lost "
                           "(0: off)", bounds=(0.0, 0.9),
                           source="assumption: glare, occlusion by the sheath, motion blur")
    burst: float = param(0.0, "s", "mean duration of a dropout on the rig clock (0: each observation "
                         "independent)", bounds=(0.0, 3600.0),
                         source="assumption: a marker lost to glare or the sheath's fold stays lost "
                                "for about a second")
    tips: DropoutTips = param("both", None, "which tips drop out: both (independently) | catheter | "
                              "sheath")

    @property
    def active(self) -> bool:
        return self.noise > 0.0 or self.dropout > 0.0


@dataclasses.dataclass(frozen=True)
class Perturbations(ParamSet):
    """Every perturbation profile of a simulated rig; each off by default."""

    kind = "perturbations"

    stall: GrowthStall = dataclasses.field(default_factory=GrowthStall)
    setback: SheathSetback = dataclasses.field(default_factory=SheathSetback)
    spread: ParameterSpread = dataclasses.field(default_factory=ParameterSpread)
    observer: ObserverPerturbations = dataclasses.field(default_factory=ObserverPerturbations)

    @property
    def twin(self) -> TwinPerturbations:
        """The twin-side profiles (what :class:`~mammobot_oc.twin.Twin` takes)."""
        return TwinPerturbations(stall=self.stall, setback=self.setback, spread=self.spread)

    @property
    def active(self) -> bool:
        """Whether any profile is on."""
        return self.twin.active or self.observer.active

    def summary(self) -> str:
        """One line naming the profiles that are on."""
        on = [name for name in ("stall", "setback", "spread", "observer") if getattr(self, name).active]
        return "perturbations: " + (", ".join(on) if on else "none")


def load_perturbations(source=None) -> Perturbations:
    """A :class:`Perturbations` from a YAML file, a mapping, an instance, or ``None`` (all off).

    ``"shipped"`` is the shipped profile :data:`PERTURBATIONS_FILE`. Errors are
    :class:`~.errors.RigError`, one line naming the file and the key.
    """
    if source is None:
        return Perturbations()
    if isinstance(source, Perturbations):
        return source
    if isinstance(source, str) and source == "shipped":
        from .. import resources
        source = resources.path(PERTURBATIONS_FILE)
    try:
        if isinstance(source, Mapping):
            return Perturbations.from_dict(dict(source), source="perturbations")
        if isinstance(source, (str, Path)):
            return load_settings(Perturbations, Path(source))
    except ParamError as exc:
        raise RigError(str(exc)) from None
    raise RigError(f"perturbations must be a YAML file, a mapping or Perturbations, got "
                   f"{type(source).__name__}")


class PerturbedObserver:
    """An observer whose observations get the vision noise and marker dropouts of ``settings``.

    Parameters
    ----------
    inner : Observer
        The rig's own observer (truth or vision); opened and closed with this one. Any other
        attribute is read from it (``frame_source``, ``registration``, ...).
    settings : ObserverPerturbations
    seed : int
        The rig's seed; the draws restart from it at :meth:`open`.
    tangent : callable, optional
        The catheter's unit tip tangent (robot frame) now, for the noisy catheter lead (the truth's
        on a simulated rig). Without it the tips' own difference gives the direction.
    """

    def __init__(self, inner, settings: ObserverPerturbations, *, seed: int = 0, tangent=None):
        if not isinstance(settings, ObserverPerturbations):
            raise RigError(f"PerturbedObserver: settings must be ObserverPerturbations, got "
                           f"{type(settings).__name__}")
        self.inner = inner
        self.settings = settings
        self.seed = int(seed)
        self._tangent = tangent
        self._restart()

    def _restart(self) -> None:
        self._rng = perturbation_rng(self.seed, "observer")
        self._lost = [False, False]          # catheter, sheath: in a dropout burst
        self._t_last = None                  # rig time of the last observation (s)

    def __getattr__(self, name):
        # only reached for names this wrapper does not have: the inner observer's extras
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def open(self) -> None:
        self.inner.open()
        self._restart()

    def close(self) -> None:
        self.inner.close()

    def _dropped(self, which: int, t: float) -> bool:
        """Tip ``which`` lost at rig time ``t``? (always one draw per tip, in a fixed order).

        A two-state Markov process in continuous time: it leaves a dropout at the rate
        ``1 / burst`` and enters one at ``dropout / (1 - dropout) / burst``, so it is lost a
        fraction ``dropout`` of the time. Between observations ``dt`` apart the probability of
        being lost relaxes from the last state toward ``dropout`` as ``exp(-dt / tau)``,
        ``tau = burst (1 - dropout)``.
        """
        s = self.settings
        u = self._rng.random()
        applies = s.tips == "both" or s.tips == ("catheter", "sheath")[which]
        if s.dropout <= 0.0 or not applies:
            return False
        memory = 0.0
        if s.burst > 0.0 and self._t_last is not None:
            memory = math.exp(-max(t - self._t_last, 0.0) / (s.burst * (1.0 - s.dropout)))
        p_lost = s.dropout + ((1.0 if self._lost[which] else 0.0) - s.dropout) * memory
        self._lost[which] = u < p_lost
        return self._lost[which]

    def observe(self) -> Observation:
        obs = self.inner.observe()
        s = self.settings
        tips = [np.array(obs.catheter_tip, float), np.array(obs.sheath_tip, float)]
        valid = [bool(obs.valid), bool(obs.sheath_valid)]
        reasons = [obs.reason, obs.sheath_reason]
        noise = []
        for k in range(2):
            dropped = self._dropped(k, float(obs.t))
            jitter = self._rng.normal(0.0, s.noise, 3) if s.noise > 0 else np.zeros(3)
            noise.append(jitter)
            if valid[k] and dropped:
                tips[k], valid[k] = np.full(3, np.nan), False
                reasons[k] = "dropout (perturbation)"
            elif valid[k]:
                tips[k] = tips[k] + jitter
        self._t_last = float(obs.t)
        lead = obs.catheter_lead_m
        if valid[0] and valid[1] and s.noise > 0:
            lead = lead + float((noise[0] - noise[1]) @ self._lead_direction(obs, lead))
        return dataclasses.replace(
            obs, catheter_tip=tips[0], sheath_tip=tips[1], valid=valid[0], sheath_valid=valid[1],
            confidence=obs.confidence if valid[0] else 0.0, reason=reasons[0],
            sheath_reason=reasons[1], catheter_lead_m=lead)

    def _lead_direction(self, obs: Observation, lead: float) -> np.ndarray:
        """Unit vector along which the lead is measured (the tip tangent, or the tips' difference)."""
        if self._tangent is not None:
            u = np.asarray(self._tangent(), float)
            if np.all(np.isfinite(u)) and np.linalg.norm(u) > 0:
                return u / np.linalg.norm(u)
        d = np.asarray(obs.catheter_tip, float) - np.asarray(obs.sheath_tip, float)
        norm = float(np.linalg.norm(d))
        if norm > 0 and np.isfinite(norm):
            return d / norm * (1.0 if not lead < 0 else -1.0)
        return np.zeros(3)
