"""The one place where both command lines turn failures into exit codes and one-line errors.

`selos-bridge` and `selos-companion` build their parsers from `Parser` and run through
`run_main`; nothing else in the project maps exceptions to exit codes.

| what happened | stderr (exactly one line) | exit |
|---|---|---|
| success | - | the command's own (0; 1 for `report` without metrics) |
| `--help` | - (the help is on stdout) | 0 |
| a bad option (argparse) | `PROG CMD: error: MESSAGE (see PROG CMD --help)` | 2 |
| `ConfigError`, `MissionError`, `LogError` (naming file and key) | `PROG: error: MESSAGE` | 2 |
| another `ValueError` (the core refusing a user's value) | `PROG: error: MESSAGE` | 2 |
| an `OSError` on a path the user named | `PROG: error: PATH: REASON` | 2 |
| another `SelosError` (`LinkError`: nobody answered) | `PROG: error: MESSAGE` | 1 |
| another `OSError` | `PROG: error: REASON` | 1 |
| stdout closed by its reader (`... \\| head -3`) | - (quiet) | 141 |
| Ctrl-C | - | 130 |
| anything else (a bug) | `PROG: internal error: TYPE: MESSAGE (SELOS_TRACEBACK=1 ...)` | 1 |

141 is 128 + SIGPIPE, what a shell reports for a C tool stopped by a closed pipe (and what
`set -o pipefail` sees); nothing is printed. `SELOS_TRACEBACK=1` in the environment lets
exceptions through with their traceback, for debugging.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from types import FrameType
from typing import NoReturn

from companion.errors import SelosError

#: Exit code for bad input (ARCHITECTURE.md).
EXIT_BAD_INPUT = 2
#: Exit code for a runtime failure.
EXIT_FAILURE = 1
#: 128 + SIGPIPE: the reader of stdout went away.
EXIT_BROKEN_PIPE = 141
#: 128 + SIGINT.
EXIT_INTERRUPTED = 130
TRACEBACK_ENV = "SELOS_TRACEBACK"


def one_line(text: str) -> str:
    """`text` on one line: inner line breaks become '; ' (so no message can span lines)."""
    parts = [p.strip() for p in str(text).splitlines() if p.strip()]
    return "; ".join(parts) if parts else "(no message)"


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: `PROG CMD: error: MESSAGE (see PROG CMD --help)`.

    Sub-command parsers made with `add_subparsers()` are of this class too (argparse uses
    the parent's class), so every level behaves the same. `--help` is unchanged.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(
            EXIT_BAD_INPUT,
            f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n",
        )


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout without a file descriptor (a test's capture)
        pass


def run_main(
    prog: str,
    build_parser: Callable[[], argparse.ArgumentParser],
    argv: Sequence[str] | None,
) -> int:
    """Parse `argv`, run the chosen command (`args.func(args) -> int`), map what it raises.

    See the module table. The command's output is flushed inside, so a closed pipe is
    caught here and not at interpreter exit.
    """

    def err(kind: str, text: str) -> None:
        print(f"{prog}: {kind}: {one_line(text)}", file=sys.stderr, flush=True)

    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help (0) or Parser.error (2)
            return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
        code: int = args.func(args)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except Exception as exc:
        if os.environ.get(TRACEBACK_ENV):
            raise
        if isinstance(exc, ValueError):
            # ConfigError / MissionError / LogError name the file and key; a plain
            # ValueError is the core refusing a value the user gave it.
            err("error", str(exc))
            return EXIT_BAD_INPUT
        if isinstance(exc, SelosError):
            err("error", str(exc))
            return EXIT_FAILURE
        if isinstance(exc, OSError):
            name = exc.filename
            reason = exc.strerror or str(exc)
            err("error", f"{name}: {reason}" if name else reason)
            return EXIT_BAD_INPUT if name else EXIT_FAILURE
        err("internal error", f"{type(exc).__name__}: {exc} ({TRACEBACK_ENV}=1 shows where)")
        return EXIT_FAILURE


@contextlib.contextmanager
def stop_on_signals(wake: Callable[[], None] = lambda: None) -> Iterator[Callable[[], bool]]:
    """SIGINT and SIGTERM ask the process's loop to stop: yields `stop_requested()` for the
    loop to poll; `wake` is called from the handler (to end a blocking wait). The handlers
    that were there before are put back on exit, whatever ends the block."""
    requested = False

    def on_signal(signum: int, frame: FrameType | None) -> None:
        nonlocal requested
        requested = True
        wake()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield lambda: requested
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
