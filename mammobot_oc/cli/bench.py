"""``mammobot-oc bench``: controllers x protocols x twin samples x seeds, on a pool or on Dask."""

from __future__ import annotations

import sys

__all__ = ["register", "run"]


def register(sub) -> None:
    from ._values import count
    p = sub.add_parser(
        "bench", help="compare controllers over twin samples (process pool or Dask)",
        description="Run every controller on every protocol over twin samples (the twin's "
                    "uncertain parameters drawn by sample_twin_params) and seeds; each run is "
                    "one experiment folder DIR/runs/<run-id>/. DIR gets bench.csv (one row per "
                    "run), summary.json (medians, spreads, paired differences with confidence "
                    "intervals, win rates) and figures/. Settings: controllers/bench.yaml (or "
                    "--config); the options below override it. A restart skips the finished "
                    "runs; Ctrl-C keeps them.")
    p.add_argument("--config", metavar="FILE.yaml",
                   help="bench settings (section bench; default: controllers/bench.yaml)")
    p.add_argument("--out", default="results/bench", metavar="DIR")
    p.add_argument("--workers", type=count(1), metavar="N",
                   help="worker processes (default: the CPU count; 1: in this process)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on Dask: 'local' (a LocalCluster of --workers processes) or a "
                        "scheduler address tcp://HOST:PORT (DIR on a shared file system)")
    p.add_argument("--controller", action="append", metavar="NAME",
                   help="controller (repeat; the first is the baseline)")
    p.add_argument("--protocol", action="append", metavar="NAME",
                   help="protocol: target, square, circle, phantom (repeat)")
    p.add_argument("--samples", type=count(1), metavar="N", help="number of twin samples")
    p.add_argument("--first-sample", type=_count, metavar="K", help="first twin sample index")
    p.add_argument("--seeds", type=_count, nargs="+", metavar="SEED", help="bench seeds")
    p.add_argument("--max-targets", type=count(1), metavar="N",
                   help="only the first N reference points of each protocol")
    p.add_argument("--targets", metavar="FILE.csv", help="targets (x_mm, y_mm) of the target "
                                                         "protocol instead of the grid")
    p.add_argument("--perturbations", metavar="FILE.yaml", help="twin perturbation profiles")
    p.add_argument("--protocols-file", metavar="FILE.yaml",
                   help="protocol placement and stop rules (default: the shipped ones)")
    p.add_argument("--rig", metavar="FILE", help="rig YAML or shipped name (default sim)")
    p.add_argument("--model", metavar="params.yaml",
                   help="identification result (default: fit the shipped dataset)")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: write bench.csv, summary.json and figures/ of the runs "
                        "finished so far")
    p.add_argument("--no-progress", action="store_true", help="no progress lines")
    p.set_defaults(func=run)


def _count(text: str) -> int:
    import argparse
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def run(args) -> int:
    from ._signals import interruptible
    with interruptible():
        return _run(args)


def _run(args) -> int:
    from ..experiments.bench import load_bench_config, run_bench
    overrides = {"controllers": args.controller, "protocols": args.protocol,
                 "samples": args.samples, "first_sample": args.first_sample,
                 "seeds": args.seeds, "max_targets": args.max_targets, "targets": args.targets,
                 "perturbations": args.perturbations, "rig": args.rig, "model": args.model,
                 "protocols_file": args.protocols_file}
    config = load_bench_config(args.config, **{k: v for k, v in overrides.items()
                                               if v is not None})
    result = run_bench(config, out=args.out, workers=args.workers, scheduler=args.scheduler,
                       progress=not args.no_progress, execute=not args.report_only)
    print(result.text())
    print(f"wrote {args.out}/ (bench.csv, summary.json, bench.yaml, figures/, runs/): "
          f"{result.ran} runs now, {result.skipped} finished before")
    if result.summary["n_failed"]:
        print(f"mammobot-oc: error: {result.summary['n_failed']} runs failed: "
              f"{', '.join(result.summary['failed'][:5])} (see runs/<run-id>/error.txt)",
              file=sys.stderr)
        return 1
    return 0
