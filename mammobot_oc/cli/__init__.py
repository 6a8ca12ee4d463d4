"""The ``mammobot-oc`` command line: thin, it parses arguments and calls the library.

Each subcommand is a module in this package with ``register(subparsers)``, which adds its parser
and sets ``func`` (called with the parsed arguments; returns an exit code). Modules are found
automatically, so a new layer adds its command without editing this file.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__
    parser = argparse.ArgumentParser(
        prog="mammobot-oc",
        description="Model identification and control for MAMMOBOT-class eversion robots "
                    "(simulated rig by default).")
    parser.add_argument("--version", action="version", version=f"mammobot-oc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("mammobot-oc: interrupted", file=sys.stderr)
        return 130
    except (ValueError, KeyError, OSError) as exc:
        # Bad input (config, dataset, port) is reported in one line; set MAMMOBOT_OC_TRACEBACK=1
        # to see where it came from.
        if os.environ.get("MAMMOBOT_OC_TRACEBACK"):
            raise
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"mammobot-oc: error: {message}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
