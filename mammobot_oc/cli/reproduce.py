"""``mammobot-oc reproduce``: the paper's whole study on the simulated rig, and its report."""

from __future__ import annotations

import sys

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser(
        "reproduce", help="run the paper's study on the simulated rig and write the report",
        description="Identification (Table II, Fig. 5), target positioning with every controller "
                    "of Fig. 6 and the MPC (Table III, Figs. 6-7), square and circle (Table IV, "
                    "Fig. 8), the phantom (Fig. 10) and a small MPC-vs-switching bench, then "
                    "DIR/report.md and DIR/report.html (figures embedded): the paper's numbers "
                    "beside ours, read from the run's files. Each step is resumable: a step "
                    "whose step.json matches its settings and outputs is skipped on a re-run. "
                    "Ctrl-C stops safely and keeps the finished steps (exit 130).")
    p.add_argument("--out", default="results/reproduce", metavar="DIR",
                   help="run folder (default results/reproduce)")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true",
                      help="a one-minute look (1 target per controller, coarser trajectories)")
    size.add_argument("--full", action="store_true",
                      help="the paper's sizes (16 targets, every controller on the trajectories)")
    size.add_argument("--section", metavar="NAME",
                      help="a section of --config (default: default)")
    p.add_argument("--config", metavar="FILE.yaml",
                   help="settings file (default: the shipped controllers/reproduce.yaml)")
    p.add_argument("--vision", action="store_true",
                   help="run on the rendered-vision rig (vision-sim) instead of the truth "
                        "observer (sim)")
    p.add_argument("--seed", type=_count(0), default=0, metavar="N", help="rig seed (default 0)")
    p.add_argument("--workers", type=_count(1), metavar="N",
                   help="experiments at once (default: 2, or 1 on one core)")
    p.add_argument("--no-bench", action="store_true", help="skip the bench step")
    p.add_argument("--fresh", action="store_true",
                   help="re-run every step even where its outputs are complete")
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    p.set_defaults(func=run)


def _count(minimum: int):
    def parse(text: str) -> int:
        import argparse
        try:
            value = int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}")
        return value
    return parse


def run(args) -> int:
    from ._signals import interruptible
    with interruptible():
        return _run(args)


def _run(args) -> int:
    from ..experiments.reproduce import load_reproduce_config, run_reproduce
    section = "quick" if args.quick else "full" if args.full else (args.section or "default")
    config = load_reproduce_config(args.config, section=section)
    result = run_reproduce(config, out=args.out, vision=args.vision, seed=args.seed,
                           workers=args.workers, bench=False if args.no_bench else None,
                           fresh=args.fresh, progress=not args.no_progress, section=section)
    print(result.table())
    print(f"report: {result.paths['report_md']} and {result.paths['report_html']}")
    if result.failed:
        print(f"mammobot-oc: {len(result.failed)} step(s) failed: "
              + ", ".join(s.name for s in result.failed), file=sys.stderr)
        return 1
    return 0
