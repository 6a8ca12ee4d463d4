"""``mammobot-oc campaign``: seeded closed-loop fault episodes on the simulated rigs, checked from below."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def _count(flag: str, lowest: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < lowest:
            raise argparse.ArgumentTypeError(
                f"{flag} must be an integer >= {lowest}, got {text!r}")
        return value
    return parse


def register(sub) -> None:
    from ..experiments.campaign import FAULT_KINDS
    p = sub.add_parser(
        "campaign", help="closed-loop fault campaign: seeded episodes with one fault each",
        description="Seeded episodes of a one-target closed-loop experiment, each with one fault "
                    "(observer, bus, servo, regulator, MPC solver, Ctrl-C) on the sim or the "
                    "emulator rig; each checked from the bus/twin side for commands outside "
                    "the limits, an unsafe end, a missing stop reason, lost cycles.csv rows and "
                    "left-behind threads or processes. DIR/summary.json (rewritten after every "
                    "episode) and DIR/episodes.csv; a new run with the same --seed and --out "
                    "resumes. Ctrl-C stops after the running episodes (exit 130).")
    p.add_argument("--episodes", type=_count("--episodes", 1), default=100, metavar="N")
    p.add_argument("--seed", type=_count("--seed", 0), default=0, metavar="S")
    p.add_argument("--out", default="results/campaign", metavar="DIR")
    p.add_argument("--workers", type=_count("--workers", 0), default=0, metavar="N",
                   help="worker processes (default 0: in this process)")
    p.add_argument("--kinds", metavar="K1,K2", type=_kinds(FAULT_KINDS),
                   help=f"fault kinds to draw from (default all: {', '.join(FAULT_KINDS)})")
    p.add_argument("--fresh", action="store_true", help="start over in DIR (else resume)")
    p.add_argument("--no-progress", action="store_true", help="no line per episode")
    p.set_defaults(func=run)


def _kinds(known):
    def parse(text: str) -> tuple[str, ...]:
        kinds = tuple(k.strip() for k in text.split(",") if k.strip())
        bad = [k for k in kinds if k not in known]
        if bad or not kinds:
            raise argparse.ArgumentTypeError(f"--kinds: unknown fault kind(s) "
                                             f"{', '.join(bad) or '(none)'}; known: {', '.join(known)}")
        return kinds
    return parse


def run(args) -> int:
    from ..experiments.campaign import FAULT_KINDS, SUMMARY_KEYS, run_campaign
    from ._signals import interruptible
    with interruptible(sigterm=False):
        result = run_campaign(args.episodes, args.seed, args.out, workers=args.workers,
                              kinds=args.kinds or FAULT_KINDS, progress=not args.no_progress,
                              fresh=args.fresh)
    print(result.table())
    print(f"wrote {args.out}/ (summary.json, episodes.csv, episodes/NNNN/)")
    if result.summary.get("interrupted"):
        print("mammobot-oc: interrupted; run the same command again to resume")
        return 130
    bad = [k for k in SUMMARY_KEYS[3:] if result.summary[k]]
    return 1 if bad else 0
