"""What one ``mammobot-oc reproduce`` run contains: :class:`ReproduceConfig` (a ParamSet).

The shipped ``controllers/reproduce.yaml`` has three sections: ``default`` (a few minutes on 2
cores), ``quick`` (about a minute) and ``full`` (the paper's sizes). The rig (``sim`` or, with
``--vision``, ``vision-sim``), the seed and the number of worker processes are not in the file:
they are arguments of the run, recorded in each step's manifest.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Optional

from ... import resources
from ...params import ParamError, ParamSet, load_settings, param

__all__ = ["ReproduceConfig", "ReproduceError", "load_reproduce_config", "REPRODUCE_FILE",
           "SECTIONS", "FIG6_CONTROLLERS"]

#: The shipped settings, relative to the repository root.
REPRODUCE_FILE = "controllers/reproduce.yaml"
SECTIONS = ("default", "quick", "full")

#: The controllers of the paper's Fig. 6 and the MPC beyond it.
FIG6_CONTROLLERS = ("switching", "switching-paper", "open-loop-mechanics",
                    "open-loop-kinematics", "mpc")


class ReproduceError(ValueError):
    """Bad input to ``reproduce`` (settings, output folder): one line naming what and where."""


_MM = {"edge_unit": "mm"}


@dataclasses.dataclass(frozen=True)
class ReproduceConfig(ParamSet):
    """The size of a reproduction run (one section of ``controllers/reproduce.yaml``)."""

    kind = "reproduce settings"

    grid: tuple[int, int] = param((2, 2), "1", "targets across x along insertion over the "
                                  "shipped grid's extent (1: its centre)", bounds=(1, 100))
    target_controllers: tuple[str, ...] = param(FIG6_CONTROLLERS, None,
                                                "controllers of the target positioning")
    trajectory_controllers: tuple[str, ...] = param(("switching", "mpc"), None,
                                                    "controllers of the square and the circle")
    phantom_controllers: tuple[str, ...] = param(("switching", "mpc"), None,
                                                 "controllers of the phantom")
    square_spacing: Optional[float] = param(None, "m", "square's step (null: the shipped one)",
                                            bounds=(1e-4, 0.1), **_MM)
    circle_points: Optional[int] = param(None, "1", "circle's steps (null: the shipped number)",
                                         bounds=(3, 10000))
    phantom_spacing: Optional[float] = param(None, "m", "phantom's step (null: the shipped one)",
                                             bounds=(1e-4, 0.1), **_MM)
    bench: bool = param(True, None, "run the MPC-vs-switching bench")
    bench_samples: int = param(2, "1", "bench: twin parameter draws", bounds=(1, 10000))
    bench_seeds: int = param(1, "1", "bench: rig seeds per draw", bounds=(1, 1000))
    bench_max_targets: int = param(2, "1", "bench: reference points per run", bounds=(1, 10000))
    bench_protocols: tuple[str, ...] = param(("target",), None, "bench: experiments")
    bench_controllers: tuple[str, ...] = param(("switching", "mpc"), None, "bench: controllers")

    def check_consistency(self) -> list[str]:
        from ...control import controller_names
        from ..protocols import EXPERIMENTS
        known = controller_names()
        errors = []
        for key in ("target_controllers", "trajectory_controllers", "phantom_controllers",
                    "bench_controllers"):
            names = getattr(self, key)
            for name in names:
                if name not in known:
                    errors.append(f"{key}: unknown controller {name!r}; known: "
                                  f"{', '.join(known)}")
            if len(set(names)) != len(names):
                errors.append(f"{key}: a controller is listed twice")
        if not self.target_controllers:
            errors.append("target_controllers is empty (Table III needs at least one)")
        for name in self.bench_protocols:
            if name not in EXPERIMENTS:
                errors.append(f"bench_protocols: unknown experiment {name!r}; one of "
                              f"{', '.join(EXPERIMENTS)}")
        return errors


def load_reproduce_config(path: str | Path | None = None, section: str = "default",
                          **overrides) -> ReproduceConfig:
    """One section of ``path`` (default: the shipped ``controllers/reproduce.yaml``).

    ``overrides`` replace fields after loading (e.g. ``bench=False``).
    """
    if path is None:
        try:
            path = resources.path(REPRODUCE_FILE)
        except resources.ResourceError as exc:
            raise ReproduceError(f"{exc}; pass --config FILE.yaml") from None
    try:
        config = load_settings(ReproduceConfig, path, section=section)
        return config.replace(**overrides) if overrides else config
    except (ParamError, TypeError) as exc:
        raise ReproduceError(str(exc)) from None
