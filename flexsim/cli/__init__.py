"""The ``flexsim`` command line. Thin: every command calls the library and prints its result.

The result goes to stdout (text, or typed JSON with ``--json``), progress and errors to stderr
(:mod:`flexsim.cli.report`). Exit codes (:data:`flexsim.cli.parser.EXIT_CODES`): 0 success,
1 internal error, 2 bad input or usage, 3 infeasible or failed plan, 4 unstable simulation.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import signal
import sys
import traceback
import warnings
from collections.abc import Callable, Sequence
from typing import NoReturn

from flexsim.cli.parser import build_parser

__all__ = [
    "EXIT_INPUT",
    "EXIT_INTERNAL",
    "EXIT_PLAN",
    "EXIT_UNSTABLE",
    "entry",
    "exit_code",
    "main",
]

EXIT_INTERNAL, EXIT_INPUT, EXIT_PLAN, EXIT_UNSTABLE = 1, 2, 3, 4


#: the longest error message printed whole [characters]; a longer one (a message quoting a
#: huge value from a library) is cut in its middle
MESSAGE_LIMIT = 2000


def _cut(message: str) -> str:
    if len(message) <= MESSAGE_LIMIT:
        return message
    cut = len(message) - MESSAGE_LIMIT
    return f"{message[: MESSAGE_LIMIT - 500]} ... ({cut} characters cut) ... {message[-500:]}"


def exit_code(error: BaseException) -> int:
    """The exit code of an error a command raised: a :class:`flexsim.infra.errors.FlexsimError`'s
    own, 2 for a file the system could not read or write (OSError), else 1: a bug, whose
    traceback ``-v`` prints (a ValueError from deep inside numpy is not the user's input)."""
    from flexsim.infra.errors import FlexsimError

    if isinstance(error, FlexsimError):
        return int(error.exit_code)
    if isinstance(error, OSError):
        return EXIT_INPUT
    return EXIT_INTERNAL


def _version() -> str:
    from flexsim.infra.provenance import provenance

    p = provenance()
    deps = ", ".join(f"{k} {v}" for k, v in p["dependencies"].items() if v)
    commit = f" (git {p['git_commit'][:12]}{', modified' if p['git_dirty'] else ''})"
    return (
        f"flexsim {p['flexsim']}{commit if p['git_commit'] else ''}; python {p['python']}; {deps}"
    )


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def entry() -> NoReturn:
    """The ``flexsim`` program: :func:`main`, and once it has returned (every output written),
    a SIGTERM or Ctrl-C changes nothing: the exit code is the command's."""
    code = main(_last=True)
    sys.exit(code)


def main(argv: Sequence[str] | None = None, *, _last: bool = False) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        print(_version())
        return 0
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return EXIT_INPUT
    from flexsim.cli.report import Reporter

    report = Reporter(args.verbosity)
    if args.verbosity <= 0:
        # rerun's own log lines (its Rust logger, set up when rerun is imported) repeat in raw
        # form what the command reports in its words, e.g. a recording that cannot be written;
        # -v keeps them, and so does a RUST_LOG the user set
        os.environ.setdefault("RUST_LOG", "off")
    root = logging.getLogger("flexsim")
    root.addHandler(report)
    root.setLevel(logging.INFO)
    shown = warnings.showwarning
    # the library's warnings (e.g. a parameter file without its identified stiffness) as lines
    warnings.showwarning = lambda message, category, *rest, **kw: report.warn(str(message))
    # SIGTERM ends the run like Ctrl-C: every half-written file is removed on the way out
    previous = signal.signal(signal.SIGTERM, _terminate)
    module, name = args.handler.split(":")
    func: Callable[[argparse.Namespace, Reporter], int] = getattr(
        importlib.import_module(f"flexsim.cli.{module}"), name
    )
    try:
        return func(args, report)
    except BrokenPipeError:  # stdout closed early (`flexsim ... | head`): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(
            "flexsim: interrupted; no half-written file is left, running the command again "
            "resumes or redoes the work",
            file=sys.stderr,
        )
        return 130
    except Exception as e:
        code = exit_code(e)
        if code == EXIT_INTERNAL:
            if args.verbosity > 0:
                traceback.print_exc()
            print(
                f"flexsim: internal error: {type(e).__name__}: {_cut(str(e))} (a bug; -v prints "
                "the traceback)",
                file=sys.stderr,
            )
        else:
            print(f"flexsim: error: {_cut(str(e))}", file=sys.stderr)
        rerun_log = sys.modules.get("flexsim.analysis.rerun_log")
        if _last and rerun_log is not None and isinstance(e, rerun_log.RecordingWriteError):
            # the recording's stream, its file writer dead, would hang when dropped and at
            # exit (rerun-sdk 0.46.1): the program ends here, its outputs already removed
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        return code
    finally:
        if _last:  # the program ends with this command's code, whatever arrives now
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        else:
            signal.signal(signal.SIGTERM, previous)
        root.removeHandler(report)
        warnings.showwarning = shown
