"""The paper's protocols (IV) as references: target grid, square, circle, phantom. SI inside.

Placement comes from ``mammobot_oc/experiments/data/protocols.yaml`` (or a user's file with the
same sections, the toolbox's one configuration mechanism: values with units, unknown keys are
errors); ``--targets FILE.csv`` (columns ``x_mm, y_mm``) replaces the grid.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from ..control import Reference, StopRules
from ..params import ParamError, ParamSet, load_settings, param

__all__ = ["ExperimentError", "GridProtocol", "SquareProtocol", "CircleProtocol",
           "PhantomProtocol", "Polyline", "Protocols", "load_protocols", "targets_from_csv",
           "PROTOCOLS_FILE", "EXPERIMENTS"]

PROTOCOLS_FILE = Path(__file__).with_name("data") / "protocols.yaml"
EXPERIMENTS = ("target", "square", "circle", "phantom")


class ExperimentError(ValueError):
    """Bad input to an experiment (protocol file, targets file): says what and where."""


def _resample(polyline: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` along the polyline, the last point included (same unit)."""
    seg = np.diff(polyline, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    s = np.concatenate([[0.0], np.cumsum(lengths)])
    n = max(1, int(math.ceil(s[-1] / spacing - 1e-9)))
    at = np.linspace(0.0, s[-1], n + 1)[1:]
    return np.column_stack([np.interp(at, s, polyline[:, 0]), np.interp(at, s, polyline[:, 1])])


_M = {"edge_unit": "mm"}


@dataclasses.dataclass(frozen=True)
class GridProtocol(ParamSet):
    """Targets evenly over a rectangle, each reached from the retracted robot (IV-B). SI."""

    kind = "target grid"

    x: tuple[float, float] = param((2e-3, 22e-3), "m", "lateral extent [min, max]",
                                   ordered=True, **_M)
    y: tuple[float, float] = param((30e-3, 90e-3), "m", "extent along insertion [min, max]",
                                   ordered=True, **_M)
    nx: int = param(4, "1", "targets across", bounds=(1, 100))
    ny: int = param(4, "1", "targets along insertion", bounds=(1, 100))
    diagonal: float = param(63.2e-3, "m", "normalisation of Table III", bounds=(0.0, 1.0),
                            open_lower=True, **_M)

    def points_m(self) -> np.ndarray:
        xs = np.linspace(*self.x, self.nx)
        ys = np.linspace(*self.y, self.ny)
        return np.array([[x, y] for y in ys for x in xs])

    def reference(self) -> Reference:
        return Reference.targets(self.points_m())


@dataclasses.dataclass(frozen=True)
class SquareProtocol(ParamSet):
    """A rectangle followed as a series of target steps (IV-C), from its (-x, -y) corner."""

    kind = "square trajectory"

    center: tuple[float, float] = param((12e-3, 60e-3), "m", "centre (x, y)", **_M)
    size: tuple[float, float] = param((20e-3, 30e-3), "m", "side lengths (x, y)",
                                      bounds=(0.0, 1.0), open_lower=True, **_M)
    spacing: float = param(5e-3, "m", "target steps along the sides", bounds=(0.0, 1.0),
                           open_lower=True, **_M)
    diagonal: float = param(36.1e-3, "m", "normalisation of Table IV", bounds=(0.0, 1.0),
                            open_lower=True, **_M)

    def corners_m(self) -> np.ndarray:
        (cx, cy), (w, h) = self.center, self.size
        return np.array([[cx - w / 2, cy - h / 2], [cx - w / 2, cy + h / 2],
                         [cx + w / 2, cy + h / 2], [cx + w / 2, cy - h / 2],
                         [cx - w / 2, cy - h / 2]])

    def points_m(self) -> np.ndarray:
        corners = self.corners_m()
        return np.vstack([corners[:1], _resample(corners, self.spacing)])[:-1]

    def reference(self) -> Reference:
        return Reference.trajectory(self.points_m())


@dataclasses.dataclass(frozen=True)
class CircleProtocol(ParamSet):
    """A circle followed as a series of target steps (IV-C), from its lowest y."""

    kind = "circle trajectory"

    center: tuple[float, float] = param((15e-3, 60e-3), "m", "centre (x, y)", **_M)
    diameter: float = param(30e-3, "m", "diameter", bounds=(0.0, 1.0), open_lower=True, **_M)
    points: int = param(20, "1", "target steps around", bounds=(3, 10000))
    diagonal: float = param(30e-3, "m", "normalisation of Table IV (the paper's: the diameter)",
                            bounds=(0.0, 1.0), open_lower=True, **_M)

    def points_m(self) -> np.ndarray:
        a = -math.pi / 2 + 2 * math.pi * np.arange(self.points) / self.points
        r = self.diameter / 2
        return np.column_stack([self.center[0] + r * np.cos(a), self.center[1] + r * np.sin(a)])

    def curve_m(self, n: int = 200) -> np.ndarray:
        a = np.linspace(0, 2 * math.pi, n)
        r = self.diameter / 2
        return np.column_stack([self.center[0] + r * np.cos(a), self.center[1] + r * np.sin(a)])

    def reference(self) -> Reference:
        return Reference.trajectory(self.points_m())


@dataclasses.dataclass(frozen=True)
class Polyline(ParamSet):
    """A centreline through points (x[i], y[i]), SI."""

    kind = "polyline"

    name: str = param("", None, "name (branches)")
    x: tuple[float, ...] = param((0.0, 0.0), "m", "x of each point", **_M)
    y: tuple[float, ...] = param((0.0, 25e-3), "m", "y of each point", **_M)

    def check_consistency(self) -> list[str]:
        if len(self.x) != len(self.y) or len(self.x) < 2:
            return [f"x and y must list the same number (at least two) of points, got "
                    f"{len(self.x)} and {len(self.y)}"]
        return []

    def points(self) -> np.ndarray:
        return np.column_stack([self.x, self.y])


@dataclasses.dataclass(frozen=True)
class PhantomProtocol(ParamSet):
    """A 2-D duct: a trunk and branches (centrelines) with walls ``half_width`` away. SI.

    The duct's lumen is the union of the tubes of radius ``half_width`` around the trunk and every
    branch's centreline (a Y seen from above); its walls are the boundary of that union. The
    reference enters the branches in order: the trunk's points (``trunk_spacing`` apart), then the
    branch's (``spacing`` apart, denser: they steer the robot into the branch). Every point but a
    branch's last is a waypoint, passed once the tip is within ``pass_tolerance`` of it; the
    branch's last point is a target that converges under the stop rules (``reached``). Between
    branches the robot goes back along its branch to the bifurcation (``between: retract``) or is
    homed and grows the trunk again (``between: home``).
    """

    kind = "duct phantom"

    half_width: float = param(4e-3, "m", "lumen radius", bounds=(0.0, 0.1), open_lower=True, **_M)
    tip_radius: float = param(0.6e-3, "m", "radius of the tracked tip (the catheter's): a "
                              "penetration is the tip's body past the wall", bounds=(0.0, 0.05),
                              **_M)
    spacing: float = param(7e-3, "m", "reference points along each branch", bounds=(0.0, 0.1),
                           open_lower=True, **_M)
    trunk_spacing: float = param(20e-3, "m", "reference points along the trunk (straight: the "
                                 "robot grows it in insertion mode)", bounds=(0.0, 1.0),
                                 open_lower=True, **_M)
    back_spacing: float = param(4e-3, "m", "reference points on the way back to the bifurcation",
                                bounds=(0.0, 0.1), open_lower=True, **_M)
    skip: float = param(8e-3, "m", "no reference points this close to the base",
                        bounds=(0.0, 1.0), **_M)
    pass_tolerance: float = param(2e-3, "m", "a waypoint is passed within this planar distance",
                                  bounds=(0.0, 0.05), **_M)
    between: Literal["retract", "home"] = param("retract", "1", "between branches: back to the "
                                                "bifurcation along the branch, or home")
    trunk: Polyline = dataclasses.field(default_factory=Polyline)
    branches: tuple[Polyline, ...] = ()

    def check_consistency(self) -> list[str]:
        names = [b.name for b in self.branches]
        if not names:
            return ["branches: give at least one branch (name, x, y)"]
        if any(not n for n in names) or len(set(names)) != len(names):
            return [f"branches need distinct non-empty names, got {names}"]
        trunk_end = self.trunk.points()[-1]
        for b in self.branches:
            if not np.allclose(b.points()[0], trunk_end, atol=1e-9):
                return [f"branches: {b.name}: starts at {(b.points()[0] * 1e3).round(3).tolist()} "
                        f"mm, not at the trunk's end {(trunk_end * 1e3).round(3).tolist()} mm "
                        f"(the bifurcation)"]
        if self.pass_tolerance >= self.half_width:
            return [f"pass_tolerance ({self.pass_tolerance * 1e3:g} mm) must be below half_width "
                    f"({self.half_width * 1e3:g} mm): a waypoint is passed inside the lumen"]
        return []

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.branches)

    @property
    def bifurcation_m(self) -> np.ndarray:
        return self.trunk.points()[-1]

    def centreline_m(self, branch: str) -> np.ndarray:
        """Trunk and branch as one polyline from the base (m)."""
        b = {p.name: p for p in self.branches}[branch].points()
        return np.vstack([self.trunk.points(), b[1:]])

    def _trunk_points(self) -> np.ndarray:
        pts = _resample(self.trunk.points(), self.trunk_spacing)
        return pts[np.hypot(pts[:, 0], pts[:, 1]) > self.skip]

    def _beyond(self, branch: str, spacing: float | None = None) -> np.ndarray:
        """The branch's reference points beyond the bifurcation (m)."""
        return _resample({p.name: p for p in self.branches}[branch].points(),
                         self.spacing if spacing is None else spacing)

    def branch_points_m(self, branch: str) -> np.ndarray:
        """Reference points from the base into ``branch`` (trunk, then branch)."""
        return np.vstack([self._trunk_points(), self._beyond(branch)])

    def _legs(self) -> list[tuple[str, np.ndarray, bool]]:
        """(label, points, ends_a_branch) in the order the reference visits them."""
        legs = []
        for k, name in enumerate(self.names):
            if k and self.between == "retract":
                # back along the previous branch's own points (the tendon relaxes with them; a
                # straight retraction at the branch's bend sweeps the tip across its outer wall)
                back = self._beyond(self.names[k - 1], self.back_spacing)[:-1][::-1]
                legs.append((f"{self.names[k - 1]} back",
                             np.vstack([back, self.bifurcation_m[None, :]]), False))
                legs.append((name, self._beyond(name), True))
            else:
                legs.append((name, self.branch_points_m(name), True))
        return legs

    def points_m(self) -> np.ndarray:
        return np.vstack([pts for _, pts, _ in self._legs()])

    def groups(self) -> tuple[str, ...]:
        out: list[str] = []
        for label, pts, _ in self._legs():
            out += [label] * len(pts)
        return tuple(out)

    def ends(self) -> dict[str, int]:
        """Index of each branch's last reference point (reached when it converged)."""
        out, i = {}, 0
        for label, pts, final in self._legs():
            i += len(pts)
            if final:
                out[label] = i - 1
        return out

    def pass_tolerances(self) -> tuple[float, ...]:
        ends = set(self.ends().values())
        return tuple(0.0 if i in ends else self.pass_tolerance for i in range(len(self.groups())))

    def reference(self) -> Reference:
        return Reference(self.points_m(), home_each=False, preview=10, groups=self.groups(),
                         home_groups=self.between == "home",
                         pass_tolerance=self.pass_tolerances())

    def lumen_of(self, label: str) -> str:
        """The branch whose lumen a reference label's leg runs in ("A back" runs in A)."""
        return label.split(" ")[0]

    def wall_distance_m(self, points_m, branch: str | None = None) -> np.ndarray:
        """Signed distance (m) of each point to the wall: < 0 inside the lumen, > 0 past it.

        ``branch``: that branch's tube (trunk + branch) only; None: the whole duct (the union).
        """
        pts = np.atleast_2d(np.asarray(points_m, float))[:, :2]
        dist = np.full(len(pts), np.inf)
        for name in (self.names if branch is None else (branch,)):
            line = self.centreline_m(name)
            for a, b in zip(line[:-1], line[1:]):
                ab = b - a
                t = np.clip(((pts - a) @ ab) / max(ab @ ab, 1e-18), 0.0, 1.0)
                dist = np.minimum(dist, np.hypot(*(pts - (a + t[:, None] * ab)).T))
        return dist - self.half_width

    def penetration_m(self, points_m, branch: str | None = None,
                      radius_m: float | None = None) -> np.ndarray:
        """Depth (m, >= 0) by which a body of ``radius_m`` (default ``tip_radius``) at each point
        passes the duct's wall (0 inside); ``branch`` as in :meth:`wall_distance_m`."""
        radius = self.tip_radius if radius_m is None else radius_m
        return np.maximum(self.wall_distance_m(points_m, branch) + radius, 0.0)


@dataclasses.dataclass(frozen=True)
class Protocols(ParamSet):
    """Every protocol's placement and the stop rules (``data/protocols.yaml``)."""

    kind = "experiment protocols"

    grid: GridProtocol = dataclasses.field(default_factory=GridProtocol)
    square: SquareProtocol = dataclasses.field(default_factory=SquareProtocol)
    circle: CircleProtocol = dataclasses.field(default_factory=CircleProtocol)
    phantom: PhantomProtocol = dataclasses.field(
        default_factory=lambda: PhantomProtocol(
            trunk=Polyline("", (0.0, 0.0), (0.0, 0.02)),
            branches=(Polyline("A", (0.0, 0.01), (0.02, 0.045)),)))
    stop: StopRules = dataclasses.field(default_factory=StopRules)


def load_protocols(path: str | Path | None = None) -> Protocols:
    """The protocols of ``path`` (default: the shipped placement); errors name the file and key."""
    path = PROTOCOLS_FILE if path is None else Path(path)
    try:
        return load_settings(Protocols, path)
    except ParamError as exc:
        raise ExperimentError(str(exc)) from None


def targets_from_csv(path: str | Path) -> Reference:
    """Targets from a CSV with columns ``x_mm, y_mm`` (robot frame), each from retracted."""
    path = Path(path)
    try:
        frame = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise ExperimentError(f"{path}: cannot read the targets: {exc}") from None
    missing = [c for c in ("x_mm", "y_mm") if c not in frame.columns]
    if missing:
        raise ExperimentError(f"{path}: no column {missing[0]!r}; a targets file has columns "
                              f"x_mm, y_mm (robot frame)")
    xy = frame[["x_mm", "y_mm"]].to_numpy(float)
    if len(xy) == 0:
        raise ExperimentError(f"{path}: no targets")
    bad = np.where(~np.all(np.isfinite(xy), axis=1))[0]
    if len(bad):
        raise ExperimentError(f"{path}: line {bad[0] + 2}: x_mm and y_mm must be numbers")
    return Reference.targets(xy * 1e-3)
