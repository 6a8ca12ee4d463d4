"""Parameters of the digital twin, in SI units, with their sources, ranges and a sampler.

All values in SI units (m, N, Pa, N m^2, s, rad). The shipped defaults live in
``mammobot_oc/twin/data/twin.yaml`` (each value written with its unit and a comment giving its source);
:func:`load_twin_params` reads it, or a user's file, through the params layer, so an unknown key is an
error naming the file and the key. :data:`PARAM_RANGES` gives the plausible range of every uncertain
value (PHYSICS.md's table, or a stated assumption), and :func:`sample_twin_params` draws parameter
sets from those ranges for Monte-Carlo studies.
"""

from __future__ import annotations

import dataclasses
import math
from importlib import resources
from pathlib import Path

import numpy as np

from ..params import DriveParams, ParamError, ParamSet, param

__all__ = ["CatheterParams", "TendonParams", "SheathParams", "AxialParams", "MountParams",
           "NumericsParams", "TwinParams", "load_twin_params", "TWIN_PARAMS_FILE", "PARAM_RANGES",
           "sample_twin_params"]

_DEG = math.pi / 180.0


@dataclasses.dataclass(frozen=True)
class CatheterParams(ParamSet):
    """Laser-notched NiTi catheter: a stiff plain proximal tube and a soft notched distal section."""

    kind = "catheter parameters"

    r_c: float = param(0.6e-3, "m", "catheter outer radius", bounds=(0.0, 0.01), open_lower=True,
                       source="paper Table I", edge_unit="mm")
    t: float = param(0.1e-3, "m", "tube wall thickness (1.2 mm OD, 1.0 mm ID)", bounds=(0.0, 0.01),
                     open_lower=True, source="assumption: Table I's 0.52 mm leaves no lumen",
                     edge_unit="mm")
    EI_proximal: float = param(2.5e-3, "N m^2", "bending stiffness of the plain proximal tube",
                               bounds=(0.0, 1.0), open_lower=True,
                               source="E pi (r_c^4 - r_i^4)/4 with E = 47 GPa; PHYSICS 2e-3..5e-3")
    EI_notched: float = param(3.0e-4, "N m^2", "effective bending stiffness of the notched section",
                              bounds=(0.0, 1.0), open_lower=True,
                              source="assumption inside PHYSICS 3e-5..6e-4")
    notch_length: float = param(40e-3, "m", "length of the notched distal section",
                                bounds=(0.0, 1.0), source="assumption", edge_unit="mm")
    lever_notched: float = param(0.725e-3, "m", "tendon lever arm in the notched section",
                                 bounds=(0.0, 0.01), open_lower=True,
                                 source="r_i - r_t + 0.35 mm neutral-axis shift; PHYSICS 0.65-0.8 mm",
                                 edge_unit="mm")
    lever_proximal: float = param(0.375e-3, "m", "tendon lever arm in the plain tube (r_i - r_t)",
                                  bounds=(0.0, 0.01), open_lower=True, source="geometry",
                                  edge_unit="mm")
    weight_per_length: float = param(0.03, "N/m", "weight of the NiTi tube per length",
                                     bounds=(0.0, 10.0), source="PHYSICS (about 0.03 N/m)")
    marker_length: float = param(3e-3, "m", "dark tip marker length (rendering)", bounds=(0.0, 0.05),
                                 source="assumption: heat-shrink band", edge_unit="mm")

    def check_consistency(self) -> list[str]:
        errors = []
        if self.t >= self.r_c:
            errors.append(f"wall thickness t = {self.t * 1e3:.4g} mm must be below r_c = "
                          f"{self.r_c * 1e3:.4g} mm")
        if self.lever_notched >= 2 * self.r_c or self.lever_proximal >= self.r_c:
            errors.append("tendon lever arms must lie inside the tube")
        return errors


@dataclasses.dataclass(frozen=True)
class TendonParams(ParamSet):
    """NiTi tendon: compliance over its whole path, superelastic plateau, lumen friction, backlash."""

    kind = "tendon parameters"

    r_t: float = param(0.125e-3, "m", "tendon radius", bounds=(0.0, 0.01), open_lower=True,
                       source="paper Table I", edge_unit="mm")
    EA: float = param(2.9e3, "N", "axial stiffness E A below the plateau", bounds=(0.0, 1e6),
                      open_lower=True, source="NiTi 0.25 mm, E 59 GPa; PHYSICS 2.0-3.7 kN",
                      edge_unit="kN")
    path_length: float = param(0.5, "m", "tendon length from the drive to the anchor at the tip",
                               bounds=(0.0, 10.0), open_lower=True, source="PHYSICS 0.2-1.0 m")
    drive_compliance: float = param(0.05e-3, "m/N", "compliance of spool, mount and sleeve",
                                    bounds=(0.0, 1.0), source="assumption", edge_unit="mm/N")
    plateau_force: float = param(24.0, "N", "superelastic plateau onset", bounds=(0.0, 1e3),
                                 open_lower=True, source="PHYSICS 20-29 N")
    plateau_EA: float = param(150.0, "N", "axial stiffness on the plateau", bounds=(0.0, 1e6),
                              open_lower=True, source="assumption: about 5 % of EA")
    plateau_smoothing: float = param(1.0, "N", "width of the smooth knee at the plateau onset",
                                     bounds=(0.0, 100.0), open_lower=True, source="assumption")
    mu: float = param(0.05, "1", "tendon-lumen friction coefficient (capstan law)",
                      bounds=(0.0, 1.0), source="PHYSICS 0.05-0.3")
    backlash: float = param(0.1e-3, "m", "half-width of the play on the tendon drive",
                            bounds=(0.0, 0.01), source="PHYSICS 0-0.3 mm", edge_unit="mm")


@dataclasses.dataclass(frozen=True)
class SheathParams(ParamSet):
    """Pressurised everting sheath: inflated-beam bending moment and the weight of its saline."""

    kind = "sheath parameters"

    r_s: float = param(2.5e-3, "m", "sheath radius", bounds=(0.0, 0.05), open_lower=True,
                       source="paper Table I", edge_unit="mm")
    EI_membrane: float = param(3.0e-4, "N m^2", "membrane bending stiffness before wrinkling",
                               bounds=(0.0, 1.0), source="PHYSICS 5e-5..1e-3")
    collapse_coefficient: float = param(math.pi, "1",
                                        "collapse moment / (P r_s^3); wrinkling starts at half",
                                        bounds=(0.0, 10.0), source="Comer-Levy: pi")
    weight_per_length: float = param(0.19, "N/m", "weight of the saline-filled sheath per length",
                                     bounds=(0.0, 10.0), source="PHYSICS (about 0.19 N/m)")


@dataclasses.dataclass(frozen=True)
class AxialParams(ParamSet):
    """Growth by eversion, sheath feed, tail tension and catheter insertion slip."""

    kind = "axial parameters"

    p_threshold: float = param(12e3, "Pa", "growth threshold (gauge)", bounds=(0.0, 1e6),
                               source="PHYSICS 5-20 kPa", edge_unit="kPa")
    growth_rate: float = param(0.2e-6, "m/(s Pa)", "growth speed per pressure above threshold",
                               bounds=(0.0, 1.0), source="assumption: 4 mm/s at 34 kPa",
                               edge_unit="mm/(s kPa)")
    growth_rate_cv: float = param(0.0, "1", "step-to-step relative spread of the growth rate",
                                  bounds=(0.0, 1.0), source="assumption (0: deterministic)")
    feed_ratio: float = param(0.5, "1", "growth per unit of active-channel feed",
                              bounds=(0.0, 1.0), open_lower=True,
                              source="PHYSICS: one unit of payout gives half a unit of growth")
    tail_mu: float = param(0.2, "1", "friction coefficient between the tail and the catheter",
                           bounds=(0.0, 1.0), source="assumption inside PHYSICS's order mu P 2 pi r_c")
    insertion_compliance: float = param(0.3e-3, "m/N", "axial compliance of the insertion drive",
                                        bounds=(0.0, 1.0), source="assumption: rollers and servo gain",
                                        edge_unit="mm/N")
    roller_grip: float = param(10.0, "N", "drag at which the insertion rollers pass half the travel",
                               bounds=(0.0, 1e4), open_lower=True,
                               source="assumption: creep of a friction roller drive")
    insert_backlash: float = param(0.05e-3, "m", "half-width of the play on the insertion drive",
                                   bounds=(0.0, 0.01), source="assumption", edge_unit="mm")
    channel_backlash: float = param(0.05e-3, "m", "half-width of the play on the channel drive",
                                    bounds=(0.0, 0.01), source="assumption", edge_unit="mm")


@dataclasses.dataclass(frozen=True)
class MountParams(ParamSet):
    """Gravity direction and the small misalignment of the robot's base (robot frame)."""

    kind = "mount parameters"

    gravity_x: float = param(0.0, "1", "gravity direction, x component (robot frame)",
                             bounds=(-1.0, 1.0), source="rig: robot lying horizontal")
    gravity_y: float = param(0.0, "1", "gravity direction, y component", bounds=(-1.0, 1.0),
                             source="rig: robot lying horizontal")
    gravity_z: float = param(-1.0, "1", "gravity direction, z component", bounds=(-1.0, 1.0),
                             source="rig: bending plane horizontal, cameras above")
    base_tilt: float = param(0.5 * _DEG, "rad", "tilt of the base tangent away from y",
                             bounds=(0.0, 10 * _DEG), source="PHYSICS <= 2 deg", edge_unit="deg")
    base_tilt_azimuth: float = param(30 * _DEG, "rad", "direction of the tilt about y (0: toward x)",
                                     bounds=(-2 * math.pi, 2 * math.pi), source="assumption",
                                     edge_unit="deg")
    base_roll: float = param(1.0 * _DEG, "rad", "roll of the bending plane about y",
                             bounds=(-20 * _DEG, 20 * _DEG), source="PHYSICS <= 5 deg",
                             edge_unit="deg")

    def check_consistency(self) -> list[str]:
        norm = math.sqrt(self.gravity_x ** 2 + self.gravity_y ** 2 + self.gravity_z ** 2)
        if not math.isclose(norm, 1.0, rel_tol=1e-3) and norm != 0.0:
            return [f"gravity direction must be a unit vector (or zero for no weight), |g| = {norm:.6g}"]
        return []

    @property
    def gravity(self) -> np.ndarray:
        """Gravity direction (unit vector, robot frame)."""
        return np.array([self.gravity_x, self.gravity_y, self.gravity_z], dtype=float)


@dataclasses.dataclass(frozen=True)
class NumericsParams(ParamSet):
    """Discretisation and solver settings of the quasi-static rod."""

    kind = "numerics"

    steps_per_segment: int = param(16, "1", "RK4 steps in each of the rod's three segments",
                                   bounds=(1, 1000), source="grid-convergence test")
    newton_tol_moment: float = param(1e-10, "1", "residual tolerance on the tip moment (N m)",
                                     bounds=(0.0, 1.0), open_lower=True, source="solver choice")
    newton_tol_tension: float = param(1e-8, "1", "residual tolerance of the tendon law (N)",
                                      bounds=(0.0, 1.0), open_lower=True, source="solver choice")
    max_rounds: int = param(20, "1", "maximum Newton rounds (three iterations each) per step",
                            bounds=(1, 1000), source="solver choice")


@dataclasses.dataclass(frozen=True)
class TwinParams(ParamSet):
    """All parameters of the digital twin (nested sets, SI inside)."""

    kind = "twin parameters"

    catheter: CatheterParams = dataclasses.field(default_factory=CatheterParams)
    tendon: TendonParams = dataclasses.field(default_factory=TendonParams)
    sheath: SheathParams = dataclasses.field(default_factory=SheathParams)
    axial: AxialParams = dataclasses.field(default_factory=AxialParams)
    mount: MountParams = dataclasses.field(default_factory=MountParams)
    numerics: NumericsParams = dataclasses.field(default_factory=NumericsParams)
    drive: DriveParams = dataclasses.field(default_factory=DriveParams)

    def check_consistency(self) -> list[str]:
        errors = []
        if self.sheath.r_s <= self.catheter.r_c:
            errors.append("sheath radius must exceed the catheter radius")
        if self.catheter.t + self.tendon.r_t > self.catheter.r_c:
            errors.append("the tendon does not fit in the catheter lumen (r_c - t < r_t)")
        return errors

    def with_value(self, dotted: str, value):
        """A copy with one nested value changed: ``params.with_value("tendon.mu", 0.0)``."""
        group, _, name = dotted.partition(".")
        if not name or not hasattr(self, group):
            raise KeyError(f"no twin parameter {dotted!r} (use group.name, e.g. 'tendon.mu')")
        sub = getattr(self, group)
        if name not in {f.name for f in dataclasses.fields(sub)}:
            raise KeyError(f"no twin parameter {dotted!r}; {group} has "
                           f"{', '.join(f.name for f in dataclasses.fields(sub))}")
        return dataclasses.replace(self, **{group: dataclasses.replace(sub, **{name: value})})

    def with_values(self, changes: dict):
        """A copy with several nested values changed at once (validated per group, after all)."""
        groups: dict[str, dict] = {}
        for dotted, value in changes.items():
            self.value(dotted)                      # raises KeyError for an unknown name
            group, _, name = dotted.partition(".")
            groups.setdefault(group, {})[name] = value
        return dataclasses.replace(self, **{g: dataclasses.replace(getattr(self, g), **kw)
                                            for g, kw in groups.items()})

    def value(self, dotted: str):
        """The value of a nested parameter by its dotted name."""
        group, _, name = dotted.partition(".")
        sub = getattr(self, group, None)
        if not isinstance(sub, ParamSet) or name not in {f.name for f in dataclasses.fields(sub)}:
            raise KeyError(f"no twin parameter {dotted!r} (use group.name, e.g. 'tendon.mu')")
        return getattr(sub, name)


TWIN_PARAMS_FILE = resources.files("mammobot_oc.twin") / "data" / "twin.yaml"


def load_twin_params(source: str | Path | None = None) -> TwinParams:
    """The shipped defaults (``None`` or ``"default"``), or a user's YAML file of the same layout."""
    if source is None or str(source) == "default":
        with resources.as_file(TWIN_PARAMS_FILE) as path:
            return TwinParams.from_yaml(path)
    path = Path(source)
    if not path.exists():
        raise ParamError(f"{path}: no such twin parameter file (use None for the shipped defaults)")
    return TwinParams.from_yaml(path)


#: Plausible range (SI) of each uncertain parameter, with its source: the Monte-Carlo sampler draws
#: uniformly inside these. Ranges are PHYSICS.md's where it gives one, otherwise stated assumptions.
PARAM_RANGES: dict[str, tuple[float, float, str]] = {
    "catheter.EI_proximal": (2e-3, 5e-3, "PHYSICS"),
    "catheter.EI_notched": (1e-4, 4e-4, "PHYSICS 3e-5..6e-4, narrowed to keep the workspace"),
    "catheter.notch_length": (30e-3, 60e-3, "assumption"),
    "catheter.lever_notched": (0.65e-3, 0.8e-3, "PHYSICS"),
    "tendon.EA": (2.0e3, 3.7e3, "PHYSICS"),
    "tendon.path_length": (0.2, 1.0, "PHYSICS"),
    "tendon.drive_compliance": (0.0, 0.2e-3, "assumption"),
    "tendon.plateau_force": (20.0, 29.0, "PHYSICS"),
    "tendon.mu": (0.03, 0.15, "PHYSICS 0.05-0.3; this model's hysteresis reaches PHYSICS's 3-6 deg "
                              "near 0.05, so the range leans low"),
    "tendon.backlash": (0.0, 0.3e-3, "PHYSICS"),
    "sheath.EI_membrane": (5e-5, 1e-3, "PHYSICS"),
    "sheath.weight_per_length": (0.15, 0.23, "assumption: +-20 %"),
    "axial.p_threshold": (5e3, 20e3, "PHYSICS"),
    "axial.growth_rate": (0.1e-6, 0.4e-6, "assumption"),
    "axial.tail_mu": (0.05, 0.3, "assumption"),
    "axial.roller_grip": (5.0, 30.0, "assumption"),
    "mount.base_tilt": (0.0, 2 * _DEG, "PHYSICS"),
    "mount.base_tilt_azimuth": (-math.pi, math.pi, "any direction"),
    "mount.base_roll": (-5 * _DEG, 5 * _DEG, "PHYSICS"),
}


def sample_twin_params(seed: int | np.random.Generator, base: TwinParams | None = None, *,
                       names=None) -> TwinParams:
    """Draw a plausible parameter set: each name of :data:`PARAM_RANGES` uniformly in its range.

    ``seed`` is an integer or a ``numpy.random.Generator`` (the only source of randomness);
    ``names`` restricts the draw to some parameters (the others keep ``base``'s values).
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    params = load_twin_params() if base is None else base
    for name in (PARAM_RANGES if names is None else names):
        if name not in PARAM_RANGES:
            raise KeyError(f"no sampling range for {name!r}; known: {', '.join(PARAM_RANGES)}")
        lo, hi, _ = PARAM_RANGES[name]
        params = params.with_value(name, float(rng.uniform(lo, hi)))
    return params
