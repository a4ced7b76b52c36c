"""The ``tortoise`` command line: a thin layer over the library.

Each subcommand lives in ``replay/commands/<name>.py`` and defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Known errors (bad input, missing files)
print one line naming the problem and exit with status 1; ``--debug`` shows the traceback.

SIGINT and SIGTERM print one line (``tortoise: interrupted (SIGINT)``) and exit 130 / 143, from
the first moment of start-up on; temporary outputs are removed on the way out (the signal
unwinds like an exception). A signal whose exception is swallowed because it landed inside a
callback from compiled code (ctypes, cffi, LIBSVM, OpenCV) is still honoured: the command
exits 130 / 143 as soon as control is back, never 0.
"""

from __future__ import annotations

import os
import signal
import sys

COMMAND_MODULES = ["demo", "simulate", "log", "vibration", "visual", "importing", "bench", "slip", "replay", "pose", "report"]


class Interrupted(BaseException):
    """Raised by the ``tortoise`` command's SIGINT/SIGTERM handler (not an ``Exception``: it unwinds everything)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


_received: list[int] = []  # signals that arrived while the command line's handlers were installed
_raising = [False]  # False while the module imports (signals are only recorded), True inside main()


def _on_signal(signum, frame):
    first = not _received
    _received.append(signum)
    if first and _raising[0]:  # a second signal during clean-up does not interrupt the clean-up
        raise Interrupted(signum)


def _install_handlers():
    """Install the command line's handlers; return a function that restores the previous ones."""
    previous = {}
    try:
        for s in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(s) is not signal.SIG_IGN:  # an ignored signal (nohup, a background job) stays ignored
                previous[s] = signal.signal(s, _on_signal)
    except ValueError:  # not the main thread: signals are not ours to handle
        return lambda: None
    hook = sys.unraisablehook

    def ignore_swallowed_interrupt(unraisable):
        # an Interrupted raised inside a compiled-code callback cannot propagate; main() honours it later
        if not isinstance(unraisable.exc_value, Interrupted):
            hook(unraisable)

    sys.unraisablehook = ignore_swallowed_interrupt

    def restore():
        for s, handler in previous.items():
            signal.signal(s, handler)
        sys.unraisablehook = hook

    return restore


if sys.argv and (os.path.basename(sys.argv[0]) == "tortoise"
                 or sys.argv[0].endswith(os.path.join("replay", "__main__.py"))):
    # run as the command: from the very start, so a Ctrl-C before main() is recorded (and
    # honoured by main() with the one line) instead of a KeyboardInterrupt traceback
    _install_handlers()

import argparse  # noqa: E402
import importlib  # noqa: E402
from contextlib import contextmanager  # noqa: E402

from replay.allocator import retain_freed_memory  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tortoise",
        description="Self-supervised terrain classification for planetary rovers: simulate or import "
        "traverses, replay them through the online agent (the wheel's vibration teaching the cameras), "
        "predict slip risk, and report ROC curves and Table I. 'tortoise demo' runs the whole study.",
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


@contextmanager
def _signals_as_exit():
    restore = _install_handlers()
    raising, _raising[0] = _raising[0], True
    try:
        yield
    finally:
        _raising[0] = raising
        restore()


def error_message(exc: BaseException) -> str:
    """The one line printed for a known error."""
    if isinstance(exc, KeyError):
        return f"missing key {exc}"
    if isinstance(exc, OSError) and exc.strerror and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror}"
    return str(exc)


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except Interrupted as exc:  # landed between two handlers
        print(f"tortoise: interrupted ({exc})", file=sys.stderr)
        return 128 + exc.signum
    finally:
        del _received[:]


def _main(argv):
    with _signals_as_exit():
        debug = False
        try:
            if _received:  # arrived during start-up, before main()
                raise Interrupted(_received[0])
            parser = build_parser()
            args = parser.parse_args(argv)
            debug = args.debug
            retain_freed_memory()  # per-frame arrays are reused instead of page-faulting every frame
            rc = int(args._run(args) or 0)
        except Interrupted as exc:
            print(f"tortoise: interrupted ({exc})", file=sys.stderr)
            return 128 + exc.signum
        except KeyboardInterrupt:  # raised by a library's own handler
            print("tortoise: interrupted (SIGINT)", file=sys.stderr)
            return 128 + signal.SIGINT
        except (ValueError, OSError, KeyError) as exc:
            if _received:  # the error is the interruption's consequence
                print(f"tortoise: interrupted ({signal.Signals(_received[0]).name})", file=sys.stderr)
                return 128 + _received[0]
            if debug:
                raise
            print(f"tortoise: error: {error_message(exc)}", file=sys.stderr)
            return 1
        except MemoryError:
            if debug:
                raise
            print("tortoise: error: out of memory (an input larger than this machine can hold?)", file=sys.stderr)
            return 1
        if _received:  # swallowed inside a compiled-code callback: honour it now
            print(f"tortoise: interrupted ({signal.Signals(_received[0]).name})", file=sys.stderr)
            return 128 + _received[0]
        return rc


if __name__ == "__main__":
    sys.exit(main())
