"""Benchmark: bench throughput (runs per minute) with vision off and on, 1 -> 2 workers.

The same small bench (both controllers, the first grid target of each twin sample) runs on one
worker (in this process) and on a pool of two, first on the ``sim`` rig (the twin's tips, no
vision) and then on ``vision-sim`` (every observation rendered by the synthetic stereo pair and
tracked). Baseline, measured in the same run: the one-worker figure; the script prints runs per
minute, the 2-worker speed-up and checks that both gave the same table (identity hash without
the wall time). The machine's load average is printed before and after: on a shared machine the
ratio, not the absolute figure, is what carries over.

    python benchmarks/bench_throughput.py [--samples 4] [--vision-samples 1] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from mammobot_oc.experiments.bench import load_bench_config, run_bench


def timed(config, out: Path, workers: int) -> tuple[float, object]:
    t0 = time.perf_counter()
    result = run_bench(config, out=out, workers=workers, progress=False)
    return time.perf_counter() - t0, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=4, help="twin samples, vision off")
    parser.add_argument("--vision-samples", type=int, default=1, help="twin samples, vision on")
    parser.add_argument("--first-sample", type=int, default=1,
                        help="first twin sample (default 1: sample 0's slow twin, perturbed, "
                             "runs its channel's travel out before reaching a target and only "
                             "spends cycles)")
    parser.add_argument("--max-targets", type=int, default=1)
    parser.add_argument("--perturbations", help="perturbation profiles (YAML)")
    parser.add_argument("--out", help="keep the benches here (default: a temporary folder)")
    args = parser.parse_args()
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench-throughput-"))
    print(f"load average before: {os.getloadavg()[0]:.1f} (1 min), {os.cpu_count()} CPUs; "
          f"benches in {root}")
    extra = {"perturbations": args.perturbations} if args.perturbations else {}
    for label, rig, samples in (("vision off (sim)", "sim", args.samples),
                                ("vision on (vision-sim)", "vision-sim", args.vision_samples)):
        if samples < 1:
            continue
        config = load_bench_config(protocols=["target"], samples=samples, rig=rig,
                                   first_sample=args.first_sample,
                                   max_targets=args.max_targets, **extra)
        t1, r1 = timed(config, root / f"{rig}-w1", 1)
        t2, r2 = timed(config, root / f"{rig}-w2", 2)
        n = len(r1.table)
        same = r1.summary["identity"]["sha256"] == r2.summary["identity"]["sha256"]
        cycles = int(r1.table["cycles"].sum())
        print(f"{label}: {n} runs ({cycles} duty cycles); 1 worker {t1:.1f} s = "
              f"{60 * n / t1:.2f} runs/min; 2 workers {t2:.1f} s = {60 * n / t2:.2f} runs/min; "
              f"speed-up {t1 / t2:.2f}x; same table: {same}; median run "
              f"{r1.table['wall_s'].median():.1f} s on 1 worker")
    print(f"load average after: {os.getloadavg()[0]:.1f} (1 min)")


if __name__ == "__main__":
    main()
