"""The ``tortoise`` command line: a thin layer over the library.

Each subcommand lives in ``replay/commands/<name>.py`` and defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Known errors (bad input, missing files)
print one line naming the problem and exit with status 1; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading

from replay.allocator import retain_freed_memory

COMMAND_MODULES = ["demo", "simulate", "log", "vibration", "visual", "importing", "bench", "slip"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tortoise",
        description="Self-supervised terrain classification for planetary rovers: simulate "
        "traverses, train and evaluate vibration and visual classifiers, import data.",
    )
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"replay.commands.{name}")
        p = sub.add_parser(
            module.NAME,
            help=module.HELP,
            description=getattr(module, "DESCRIPTION", module.HELP),
            formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        )
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def _exit_on_sigterm(signum, frame):
    # SystemExit unwinds like any exception, so temporary outputs are removed on the way out
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    retain_freed_memory()  # per-frame arrays are reused instead of page-faulting every frame
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        return int(args._run(args) or 0)
    except (ValueError, OSError, KeyError) as exc:
        if args.debug:
            raise
        message = str(exc) if not isinstance(exc, KeyError) else f"missing key {exc}"
        print(f"tortoise: error: {message}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("tortoise: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
