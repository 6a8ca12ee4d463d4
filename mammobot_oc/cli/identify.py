"""``mammobot-oc identify``: fit every model to a curvature dataset and reproduce Table II / Fig. 5."""

from __future__ import annotations

import dataclasses
import sys


def register(sub) -> None:
    p = sub.add_parser(
        "identify", help="fit every model to a curvature dataset (Table II, Fig. 5)",
        description="Least-squares identification of every model (K1, K2, M1-M3 of the paper and "
                    "the consistent model MC beyond it) on a curvature dataset in the schema of "
                    "datasets/README.md. Prints Table II beside the paper's values and writes "
                    "table2.csv, params.yaml, fits.json, residuals.csv and fig5.png "
                    "(all or nothing).")
    p.add_argument("--data", metavar="FILE.csv",
                   help="dataset CSV (with FILE.yaml beside it); default: the shipped "
                        "datasets/curvature_sweep/curvature_sweep.csv")
    p.add_argument("--config", metavar="FILE.yaml",
                   help="study settings (e.g. identification/table2.yaml); flags override it")
    p.add_argument("--out", metavar="DIR", help="output folder (default: results/identification)")
    p.add_argument("--models", nargs="+", metavar="NAME", help="models to fit (default: all six)")
    p.add_argument("--residual", choices=("curvature", "tip"),
                   help="fit residuals in curvature (default, as Table II) or tip position")
    p.add_argument("--method", choices=("lm", "ipopt"), help="local solver (default: lm)")
    p.add_argument("--multistart", type=int, metavar="N", help="extra local starts (default 4)")
    p.add_argument("--folds", type=int, metavar="K", help="k of k-fold cross-validation (default 5)")
    p.add_argument("--no-r-o", action="store_true", help="do not add the K2+r_o extra")
    p.add_argument("--no-figure", action="store_true", help="do not draw fig5.png")
    p.add_argument("--details", action="store_true", help="print every fit's full result table")
    # identify leaves no process, thread or log behind: it may end the process directly (cli.main)
    p.set_defaults(func=run, exit_directly=True)


def _config(args):
    # imported here: the parser of every command is built at start-up, the library only for this one
    from ..identification.study import StudyConfig
    config = StudyConfig.from_yaml(args.config) if args.config else StudyConfig()
    changes = {}
    if args.data:
        changes["data"] = args.data
    if args.out:
        changes["out"] = args.out
    if args.models:
        changes["models"] = tuple(args.models)
    if args.no_r_o:
        changes["fit_k2_offset"] = False
    if args.no_figure:
        changes["figure"] = False
    flags = {"residual": "--residual", "method": "--method", "multistart": "--multistart",
             "cv_folds": "--folds"}
    option_changes = {key: getattr(args, flag.lstrip("-").replace("-", "_"))
                      for key, flag in flags.items()
                      if getattr(args, flag.lstrip("-").replace("-", "_")) is not None}
    for key, value in option_changes.items():
        try:
            dataclasses.replace(config.options, **{key: value})
        except ValueError as exc:
            # the flag named at the edge, the mechanism's reason after it
            raise ValueError(f"{flags[key]} {value}: {exc}") from None
    if option_changes:
        changes["options"] = dataclasses.replace(config.options, **option_changes)
    return dataclasses.replace(config, **changes)


def run(args) -> int:
    # a job started in the background inherits SIGINT ignored: Ctrl-C and kill -INT must still
    # end the run with the finished fits written and exit 130, as for the other long commands
    from ._signals import interruptible
    with interruptible(sigterm=False):
        return _run(args)


def _run(args) -> int:
    config = _config(args)

    def progress(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    from ..identification.study import run_table2
    study = run_table2(config, progress=progress)
    try:
        paths = study.write()
    except KeyboardInterrupt:
        print(f"mammobot-oc: interrupted while writing: nothing of this run was written; "
              f"{config.out} is as it was", file=sys.stderr)
        return 130
    print()
    if args.details:
        for r in study.results:
            print(r.table())
            print()
    print(study.format())
    print()
    print(f"fitted {len(study.results)} models in {study.time_s:.2f} s; wrote "
          + ", ".join(str(p) for p in paths.values()))
    if study.interrupted:
        print("mammobot-oc: interrupted: the fits above were finished and written; the rest were "
              "not run", file=sys.stderr)
        return 130
    return 0
