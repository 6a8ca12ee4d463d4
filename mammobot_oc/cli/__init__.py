"""The ``mammobot-oc`` command line: thin, it parses arguments and calls the library.

Each subcommand is a module in this package with ``register(subparsers)``, which adds its parser
and sets ``func`` (called with the parsed arguments; returns an exit code). Modules are found
automatically, so a new layer adds its command without editing this file.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import pkgutil
import sys

__all__ = ["main", "build_parser"]


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of every subcommand, or only of ``command`` when a module of that name exists.

    Building only the command's own parser spares every other layer's imports at start-up
    (``mammobot-oc identify`` does not import the hardware layer); ``--help`` and unknown
    commands get the full parser.
    """
    from .. import __version__
    parser = argparse.ArgumentParser(
        prog="mammobot-oc",
        description="Model identification and control for MAMMOBOT-class eversion robots "
                    "(simulated rig by default).")
    parser.add_argument("--version", action="version", version=f"mammobot-oc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    modules = [info.name for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name)
               if not info.name.startswith("_")]
    if command in modules:
        modules = [command]
    for name in modules:
        module = importlib.import_module(f"{__name__}.{name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    words = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(words[0] if words and not words[0].startswith("-") else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    code = _run(args)
    if argv is None and getattr(args, "exit_directly", False):
        # the process's entry point, for a command that leaves nothing to clean up (it sets
        # exit_directly): end here rather than in the interpreter's finalisation, where Python
        # puts back the default SIGINT action and a Ctrl-C kills the finished process (exit -2,
        # no message). From here on a Ctrl-C only makes the exit code 130.
        _exit_process(code)
    return code


def _exit_process(code: int) -> None:
    import signal
    caught = []
    signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        # a SIGINT that came during a flush whose write completed in parts has run only the C-level
        # handler; CPython runs the Python one at its next check, which os._exit would pre-empt.
        # A call of a Python function is such a check (at the function's start).
        _run_pending_signal_handlers()
        if caught and code != 130:
            code = 130
            with contextlib.suppress(OSError):
                os.write(2, b"mammobot-oc: interrupted\n")
        os._exit(code)


def _run_pending_signal_handlers() -> None:
    """Nothing: calling it lets CPython run the signal handlers that are due."""


def _run(args) -> int:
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
