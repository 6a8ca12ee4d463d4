"""``mammobot-oc twin``: the paper's duty cycle on the twin, uncorrected, and the drift it leaves.

Runs growth cycles (paper III-D) through the rig's executor, the same duty-cycle planner, limits
and safe stop a controller uses (``Command("grow", ...)`` per cycle), with nothing correcting the
catheter-sheath alignment, and prints the lengths and the tip-to-tip distance from the rig's
ground truth. The default rig is the simulated one (``hardware/rigs/sim.yaml``); ``--rig emulator``
runs the same cycles over the Dynamixel bus emulator with the twin behind it.
"""

from __future__ import annotations

import sys

import numpy as np

from ._values import count, real


def register(sub) -> None:
    p = sub.add_parser(
        "twin", help="the paper's duty cycle on the twin, uncorrected: growth and drift",
        description="Growth duty cycles (paper III-D) on a simulated rig through the executor, "
                    "with nothing correcting the catheter-sheath alignment; prints the sheath and "
                    "catheter lengths and the tip-to-tip distance from the twin's ground truth.")
    p.add_argument("--rig", default="sim",
                   help="rig name in hardware/rigs/ or a rig YAML file (default: sim)")
    p.add_argument("--cycles", type=count(0, 100000), default=30,
                   help="growth cycles to run (default 30)")
    p.add_argument("--pull-mm", type=real(0.0, 100.0), default=1.5,
                   help="tendon pull applied first and held (mm, default 1.5)")
    p.add_argument("--insert-mm", type=real(0.0, 1000.0, lo_open=True),
                   help="net insertion asked of each cycle (mm; default: a full cycle, "
                        "limits.insert_per_cycle_m)")
    p.add_argument("--every", type=count(1), default=10, help="print every N cycles (default 10)")
    p.add_argument("--seed", type=count(0), help="overrides the rig file's seed")
    p.add_argument("--perturbations", metavar="FILE.yaml",
                   help="perturbation profiles of the twin (growth stalls, sheath set-back, ...; "
                        "'shipped': controllers/perturbations.yaml)")
    p.add_argument("--figure", metavar="FILE.png",
                   help="sim rig: draw the sheath and catheter length over every twin step, and print "
                        "the growth per cycle, mean set-back and stalled time")
    p.set_defaults(func=run)


def _line(label: str, truth, report) -> str:
    if truth is None:        # a real rig knows only its own estimate
        return f"{label}: catheter {report.catheter_length_m * 1e3:.2f} mm (executor estimate)"
    gap = float(np.linalg.norm(truth.catheter_tip - truth.sheath_tip))
    return (f"{label}: sheath {truth.sheath_length_m * 1e3:.2f} mm, catheter "
            f"{truth.catheter_length_m * 1e3:.2f} mm, tip distance {gap * 1e3:.2f} mm")


def run(args) -> int:
    from ..hardware import Command
    from ..rig import load_perturbations, load_rig

    perturbations = load_perturbations(args.perturbations) if args.perturbations else None
    with load_rig(args.rig, seed=args.seed, perturbations=perturbations) as rig:
        limits = rig.limits
        if args.figure:
            if not hasattr(rig.executor, "trace"):
                print(f"mammobot-oc: error: --figure needs the sim rig's executor (the {args.rig} rig "
                      f"has {type(rig.executor).__name__})", file=sys.stderr)
                return 2
            rig.executor.trace = []
        if rig.perturbations.active:
            print(rig.perturbations.summary())
        insert_m = limits.insert_per_cycle_m if args.insert_mm is None else args.insert_mm * 1e-3
        print(f"rig {args.rig}: {args.cycles} growth cycles of {insert_m * 1e3:.3f} mm net "
              f"(full cycle {limits.insert_per_cycle_m * 1e3:.3f} mm, "
              f"{limits.cycle_duration_s:g} s), tendon pull {args.pull_mm:g} mm, uncorrected")
        report = rig.executor.read()
        if args.pull_mm:
            report = rig.executor.apply(Command("steer", tendon_m=args.pull_mm * 1e-3))
        print(_line("start", rig.truth(), report), flush=True)
        flagged = set()
        for cycle in range(1, args.cycles + 1):
            report = rig.executor.apply(Command("grow", insert_m=insert_m))
            for axis in report.saturated:
                if axis not in flagged:       # say once which limit stopped the growth
                    flagged.add(axis)
                    print(f"cycle {cycle}: {axis} at its limit: "
                          + ("; ".join(report.notes) or "clipped"), file=sys.stderr)
            if cycle % args.every == 0 or cycle == args.cycles:
                print(_line(f"cycle {cycle}", rig.truth(), report), flush=True)
        if rig.executor.state == "faulted":
            print(f"mammobot-oc: the executor faulted: {rig.executor.fault_reason}", file=sys.stderr)
            return 1
        if args.figure:
            _figure(args.figure, rig, args.perturbations)
    return 0


def _figure(path: str, rig, source) -> None:
    from pathlib import Path

    import pandas as pd

    from ..experiments.growth_trace import fig_growth_trace, growth_trace_stats
    trace = pd.DataFrame(rig.executor.trace)
    name = Path(source).stem if source and rig.perturbations.twin.active else "unperturbed"
    stats = growth_trace_stats(trace, rig.executor.twin.params.axial.p_threshold * 1e-3)
    print(f"trace: {stats['growth_per_cycle_mm']:.3f} mm of sheath per growth cycle, mean set-back "
          f"{stats['mean_setback_mm']:.2f} mm per zig-zag, {stats['stalled_s']:.1f} s of "
          f"{stats['duration_s']:.1f} s stalled")
    fig_growth_trace({name: trace}).savefig(path, dpi=110)
    print(f"wrote {path}")
