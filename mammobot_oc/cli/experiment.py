"""``mammobot-oc experiment target|square|circle|phantom``: the paper's experiments on a rig."""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["register", "run"]


def register(sub) -> None:
    from ._values import count
    from ..control import controller_names
    from ..experiments import EXPERIMENTS
    p = sub.add_parser(
        "experiment", help="run a paper experiment (Tables III-IV, Figs. 6-8, 10) on a rig",
        description="Target positioning (16 targets over a 60 x 20 mm grid, each from retracted), "
                    "square and circle trajectories (series of target steps) or the duct "
                    "phantom, with a controller on a rig. DIR gets metrics.json, cycles.csv "
                    "(flushed every cycle), config.yaml, summary.json and figures/. Ctrl-C stops "
                    "safely (vented), keeps cycles.csv and exits 130.")
    p.add_argument("experiment", choices=EXPERIMENTS)
    p.add_argument("--controller", action="append", metavar="NAME",
                   help=f"controller ({', '.join(controller_names())}; default switching); "
                        f"repeat to compare several, each in DIR/NAME/ with comparison figures in "
                        f"DIR/figures/")
    p.add_argument("--rig", default="sim", metavar="FILE",
                   help="rig YAML or shipped name (sim, emulator, vision-sim; default sim)")
    p.add_argument("--out", default="results/experiment", metavar="DIR")
    p.add_argument("--targets", metavar="FILE.csv", help="targets (columns x_mm, y_mm) instead "
                                                         "of the grid")
    p.add_argument("--twin-params", metavar="FILE.yaml", help="twin parameters of a simulated rig")
    p.add_argument("--model", metavar="params.yaml",
                   help="identification result of `mammobot-oc identify` (default: fit the "
                        "shipped dataset)")
    p.add_argument("--model-name", metavar="NAME", help="model in params.yaml (default: the "
                                                        "controller's setting, M2)")
    p.add_argument("--controller-config", metavar="FILE.yaml",
                   help="controller settings (default: the shipped controllers/switching.yaml)")
    p.add_argument("--protocols", metavar="FILE.yaml",
                   help="protocol placement and stop rules (default: the shipped one)")
    p.add_argument("--perturbations", metavar="FILE.yaml",
                   help="perturbation profiles of the simulated rig: growth stalls, sheath set-back, "
                        "friction/creep/backlash spread, vision noise and marker dropouts (all off "
                        "by default; 'shipped' is controllers/perturbations.yaml); drawn from --seed")
    p.add_argument("--seed", type=_seed, default=0, metavar="N")
    p.add_argument("--twin-sample", type=_twin_sample, metavar="N",
                   help="draw the twin's uncertain parameters (sample_twin_params(N)) around "
                        "--twin-params or the rig's twin")
    p.add_argument("--max-targets", type=count(1), metavar="N",
                   help="run only the first N reference points")
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def _seed(text: str) -> int:
    import argparse
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be a non-negative integer, got {text!r}")
    if value < 0:
        raise argparse.ArgumentTypeError(f"--seed must be a non-negative integer, got {text!r}")
    return value


def _twin_sample(text: str) -> int:
    import argparse
    try:
        return _seed(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"--twin-sample must be a non-negative integer, got "
                                         f"{text!r}") from None


def run(args) -> int:
    from ._signals import interruptible
    with interruptible():
        return _run(args)


def _run(args) -> int:
    import pandas as pd

    from ..experiments import ExperimentConfig, run_experiment
    from ..experiments.figures import fig_compare, fig_modes, fig_positioning
    names = args.controller or ["switching"]
    if len(set(names)) != len(names):
        print("mammobot-oc: error: --controller lists a name twice", file=sys.stderr)
        return 2
    results = {}
    for name in names:
        out = Path(args.out) if len(names) == 1 else Path(args.out) / name
        config = ExperimentConfig(args.experiment, controller=name, rig=args.rig, out=str(out),
                                  targets=args.targets, twin_params=args.twin_params,
                                  model=args.model, model_name=args.model_name,
                                  controller_config=args.controller_config,
                                  protocols=args.protocols, seed=args.seed,
                                  progress=not args.no_progress, max_targets=args.max_targets,
                                  twin_sample=args.twin_sample,
                                  perturbations=args.perturbations)
        result = run_experiment(config)
        results[name] = result
        print(result.table())
        print(f"wrote {out}/ (metrics.json, cycles.csv, config.yaml, summary.json, figures/)")
        print()
    if len(names) > 1:
        figures = Path(args.out) / "figures"
        figures.mkdir(parents=True, exist_ok=True)
        runs = {n: pd.read_csv(r.paths["cycles"]) for n, r in results.items()}
        n_targets = min(r.metrics["n_targets"] for r in results.values())
        for i in range(min(n_targets, 4)):
            fig_positioning(runs, target=i).savefig(figures / f"compare_target{i}.png", dpi=110)
            fig_modes(runs, target=i).savefig(figures / f"compare_modes{i}.png", dpi=110)
        fig_compare({n: r.metrics for n, r in results.items()}).savefig(
            figures / "compare_targets.png", dpi=110)
        print(f"comparison figures in {figures}/")
    return 0
