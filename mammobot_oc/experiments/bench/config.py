"""What a bench runs: :class:`BenchConfig` (``controllers/bench.yaml``) and its runs.

A bench is the product controllers x protocols x twin samples x seeds; every element is one
:class:`BenchRun`, one experiment folder ``DIR/runs/<run_id>/``. The twin sample ``k`` draws the
twin's uncertain parameters with :func:`~mammobot_oc.twin.sample_twin_params` ``(k, base)``; the
rig seed (twin and observer noise, perturbation draws) comes from ``(seed, sample)`` alone, so the
controllers of one (protocol, sample, seed) meet the same twin and the same disturbances: their
results are paired.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Mapping, Optional

import numpy as np

from ... import resources
from ...params import ParamError, ParamSet, load_yaml_mapping, param
from ..protocols import EXPERIMENTS, ExperimentError

__all__ = ["BenchConfig", "BenchError", "BenchRun", "load_bench_config", "bench_runs",
           "rig_seed", "BENCH_FILE"]

#: The shipped bench settings (section ``bench``), relative to the repository root.
BENCH_FILE = "controllers/bench.yaml"


class BenchError(ExperimentError):
    """A bench that cannot run as configured (one line naming what and where)."""


@dataclasses.dataclass(frozen=True)
class BenchConfig(ParamSet):
    """Settings of ``mammobot-oc bench`` (section ``bench`` of ``controllers/bench.yaml``)."""

    kind = "bench settings"

    controllers: tuple[str, ...] = param(("switching", "mpc"), None,
                                         "controllers to compare; the first is the baseline of "
                                         "the paired differences")
    protocols: tuple[str, ...] = param(("target", "square"), None,
                                       "experiments (target, square, circle, phantom)")
    samples: int = param(20, "1", "number of twin samples (sample_twin_params indices)",
                         bounds=(1, 100000))
    first_sample: int = param(0, "1", "index of the first twin sample", bounds=(0, 10**9))
    seeds: tuple[int, ...] = param((0,), "1", "bench seeds (with the sample: the rig seed)",
                                   bounds=(0, 2**31 - 1))
    rig: str = param("sim", None, "rig name or rig YAML")
    targets: Optional[str] = param(None, None, "CSV x_mm, y_mm for the target protocol "
                                               "(null: the 16-target grid)")
    max_targets: Optional[int] = param(None, "1", "run only the first N reference points of "
                                                  "every protocol (null: all)", bounds=(1, 10**6))
    perturbations: Optional[str] = param(None, None, "twin perturbation profiles (YAML, or "
                                                     "'shipped': controllers/perturbations.yaml; "
                                                     "null: none)")
    twin_params: Optional[str] = param(None, None, "base of the twin draws (null: the rig's "
                                                   "twin)")
    model: Optional[str] = param(None, None, "params.yaml of `mammobot-oc identify` (null: fit "
                                             "the shipped dataset)")
    model_name: Optional[str] = param(None, None, "model in params.yaml (null: each "
                                                  "controller's setting)")
    protocols_file: Optional[str] = param(None, None, "protocol placement and stop rules "
                                                      "(null: the shipped ones)")
    controller_configs: Mapping[str, str] = param({}, None, "controller name -> controller YAML "
                                                            "(default: the shipped file)")
    realtime_deadline: bool = param(False, None,
                                    "keep a controller's wall-clock solve deadline (the MPC's); "
                                    "false lifts it, so the table depends on the seeds only")
    bootstrap: int = param(2000, "1", "bootstrap resamples of the paired differences",
                           bounds=(100, 10**6))
    confidence: float = param(0.95, "1", "level of the confidence intervals",
                              bounds=(0.5, 0.999))

    def check_consistency(self) -> list[str]:
        errors = []
        if not self.controllers:
            errors.append("controllers is empty")
        if len(set(self.controllers)) != len(self.controllers):
            errors.append(f"controllers lists a name twice: {list(self.controllers)}")
        if not self.protocols:
            errors.append("protocols is empty")
        for name in self.protocols:
            if name not in EXPERIMENTS:
                errors.append(f"protocols: unknown protocol {name!r}; one of "
                              f"{', '.join(EXPERIMENTS)}")
        if len(set(self.protocols)) != len(self.protocols):
            errors.append(f"protocols lists a name twice: {list(self.protocols)}")
        if not self.seeds:
            errors.append("seeds is empty")
        if len(set(self.seeds)) != len(self.seeds):
            errors.append(f"seeds lists a seed twice: {list(self.seeds)}")
        if self.targets is not None and "target" not in self.protocols:
            errors.append("targets applies to the target protocol, which is not in protocols")
        for name in self.controller_configs:
            if name not in self.controllers:
                errors.append(f"controller_configs: {name!r} is not in controllers")
        return errors

    @property
    def sample_indices(self) -> tuple[int, ...]:
        return tuple(range(self.first_sample, self.first_sample + self.samples))

    def resolved(self, folder: Path) -> "BenchConfig":
        """A copy whose relative file paths are taken relative to ``folder`` (the bench file's)."""
        def fix(value):
            if value is None or value == "shipped":     # "shipped": a packaged file, no path
                return value
            p = Path(value)
            return str(p if p.is_absolute() else (folder / p).resolve())
        changes = {name: fix(getattr(self, name)) for name in
                   ("targets", "perturbations", "twin_params", "model", "protocols_file")}
        if self.rig.endswith((".yaml", ".yml")) or "/" in self.rig:
            changes["rig"] = fix(self.rig)
        changes["controller_configs"] = {k: fix(v) for k, v in self.controller_configs.items()}
        return dataclasses.replace(self, **changes)


#: Keys :func:`load_bench_config` accepts as overrides, besides every field name.
_OVERRIDES = tuple(f.name for f in dataclasses.fields(BenchConfig))


def load_bench_config(path: str | Path | None = None, **overrides) -> BenchConfig:
    """The bench settings of ``path`` (section ``bench``; default: the shipped
    ``controllers/bench.yaml``), with ``overrides`` (``samples=4``, ``seeds=[0, 1]``,
    ``controllers=["switching", "mpc"]``, ``protocols=["target"]``, ``max_targets=2``, ... any
    field) applied on top. Relative paths in the file are relative to the file's folder; paths
    given as overrides are relative to the working directory. Errors are one-line
    :class:`BenchError` naming the file and the key."""
    if path is None:
        path = resources.path(BENCH_FILE)
    path = Path(path)
    if not path.is_file():
        raise BenchError(f"{path}: no such bench file")
    try:
        data = load_yaml_mapping(path)
        if "bench" not in data:
            raise BenchError(f"{path}: no section 'bench' (sections: {', '.join(map(str, data))})")
        config = BenchConfig.from_dict(data["bench"] or {}, source=f"{path}: bench")
    except ParamError as exc:
        raise BenchError(str(exc)) from None
    config = config.resolved(path.resolve().parent)
    unknown = [k for k in overrides if k not in _OVERRIDES]
    if unknown:
        raise BenchError(f"load_bench_config: unknown override {unknown[0]!r}; known: "
                         f"{', '.join(_OVERRIDES)}")
    if overrides:
        values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in overrides.items()}
        try:
            config = dataclasses.replace(config, **values).resolved(Path.cwd())
        except ParamError as exc:
            raise BenchError(f"{path}: overrides: {exc}") from None
    return config


def rig_seed(seed: int, sample: int) -> int:
    """The rig seed of (bench seed, twin sample): independent streams for every pair, the same
    for every controller and protocol (what makes the runs paired)."""
    return int(np.random.SeedSequence([int(seed), int(sample)]).generate_state(1)[0] >> 1)


@dataclasses.dataclass(frozen=True)
class BenchRun:
    """One run of the bench: an experiment folder ``runs/<run_id>/``."""

    index: int
    controller: str
    protocol: str
    sample: int
    seed: int

    @property
    def rig_seed(self) -> int:
        return rig_seed(self.seed, self.sample)

    @property
    def run_id(self) -> str:
        return f"{self.protocol}-{self.controller}-s{self.sample:04d}-seed{self.seed}"


def bench_runs(config: BenchConfig) -> list[BenchRun]:
    """Every run of ``config`` in the table's order: controller, protocol, sample, seed (each in
    the order the settings list them). ``index`` is the row of ``bench.csv``."""
    runs = []
    for controller in config.controllers:
        for protocol in config.protocols:
            for sample in config.sample_indices:
                for seed in config.seeds:
                    runs.append(BenchRun(len(runs), controller, protocol, sample, seed))
    return runs
