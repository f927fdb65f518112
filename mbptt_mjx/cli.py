"""The single `mbptt` command line.

Each command group lives in its own module and exposes
``register(subparsers)``, which adds one sub-parser whose leaf commands set
``func`` (called with the parsed namespace, returning an exit code). Groups
are imported lazily so that `mbptt maze ...` never loads JAX.

Exit codes: 0 success, 2 a user error (one line on stderr: `mbptt: error:
...`), 130 an interrupt (Ctrl-C). See docs/run_folders.md.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import signal
import sys

# group name -> module that registers it
GROUPS = {
    "organism": "mbptt_mjx.commands.organism",
    "bicycle": "mbptt_mjx.commands.bicycle",
    "maze": "mbptt_mjx.commands.maze",
    "render": "mbptt_mjx.commands.render",
    "baselines": "mbptt_mjx.commands.baselines",
}
# groups whose commands run JAX programs: run as their own process, they restart it once with glibc
# asked for transparent huge pages (host.reexec_with_huge_pages; `mbptt maze` runs no JAX,
# `mbptt baselines` trains with torch, whose allocation under it was not measured)
JAX_GROUPS = ("organism", "bicycle", "render")


class CLIError(Exception):
    """A user error: printed as one line on stderr, exit code 2."""


INTERRUPTED = "mbptt: interrupted; files already written are kept (a train command continues with --resume)"


class _Interrupts:
    """SIGINT while `mbptt` runs as its own process (main() without argv).

    The first Ctrl-C raises KeyboardInterrupt as usual; one that lands in a
    garbage-collector callback, where Python would print and swallow it (JAX
    has one), is handled again a moment later (SIGALRM), outside it. A second
    Ctrl-C (e.g. while start-up threads are still compiling) exits at once with
    130 instead of letting the interpreter abort mid-shutdown. `seen`: an
    interrupt arrived, even if it surfaced as another exception (an
    ImportError from a C extension interrupted in its initialisation)."""

    seen = False
    deferred = 0

    @classmethod
    def install(cls) -> None:
        if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
            return  # started with SIGINT ignored (nohup, a background job): keep it so
        signal.signal(signal.SIGINT, cls._on_sigint)
        signal.signal(signal.SIGALRM, cls._on_alarm)

    @classmethod
    def _on_sigint(cls, signum, frame) -> None:
        if _in_gc_callback(frame):
            cls.deferred += 1
            signal.setitimer(signal.ITIMER_REAL, 0.02)
            return
        cls._interrupt(1)

    @classmethod
    def _on_alarm(cls, signum, frame) -> None:
        if not cls.deferred:
            return
        if _in_gc_callback(frame):
            signal.setitimer(signal.ITIMER_REAL, 0.02)
            return
        n, cls.deferred = cls.deferred, 0
        cls._interrupt(n)

    @classmethod
    def _interrupt(cls, n: int) -> None:
        if cls.seen or n > 1:
            _hard_exit(130, INTERRUPTED)
        cls.seen = True
        raise KeyboardInterrupt


def _in_gc_callback(frame) -> bool:
    codes = [getattr(cb, "__code__", None) for cb in gc.callbacks]
    while frame is not None:
        if frame.f_code in codes:
            return True
        frame = frame.f_back
    return False


def _hard_exit(code: int, message: str) -> None:
    """Exit now, skipping the interpreter's shutdown (which would wait for
    background compile threads); everything on disk is already consistent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed pipe
            pass
    try:
        os.write(2, (message + "\n").encode())
    except OSError:
        pass
    os._exit(code)


def build_parser(groups: list[str] | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mbptt",
        description=(
            "Train memory-augmented controllers by backpropagation through time "
            "through differentiable physics (MuJoCo MJX), and the thesis's grid "
            "maze by memory-augmented tabular Q-learning."
        ),
    )
    sub = parser.add_subparsers(dest="group", metavar="{" + ",".join(GROUPS) + "}")
    sub.required = True
    for name in groups or list(GROUPS):
        importlib.import_module(GROUPS[name]).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one `mbptt` command; returns its exit code. Without `argv` (the
    `mbptt` executable, `python -m mbptt_mjx.cli`) this process is the command:
    SIGINT is handled as `_Interrupts` says and an interrupt exits at once."""
    own_process = argv is None
    if own_process:
        _Interrupts.install()
    try:
        argv = list(sys.argv[1:] if argv is None else argv)
        # Import only the group asked for (keeps `mbptt maze` JAX-free and fast);
        # `mbptt --help` or an unknown group builds the full parser.
        groups = [argv[0]] if argv and argv[0] in GROUPS else None
        if own_process and groups and groups[0] in JAX_GROUPS:
            from mbptt_mjx.host import reexec_with_huge_pages

            reexec_with_huge_pages()  # before any work: returns where there is nothing to change
        parser = build_parser(groups)
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except CLIError as e:
        print(f"mbptt: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if own_process:
            _hard_exit(130, INTERRUPTED)
        print(INTERRUPTED, file=sys.stderr)
        return 130
    except Exception:
        if own_process and _Interrupts.seen:  # the interrupt surfaced as another error
            _hard_exit(130, INTERRUPTED)
        raise


if __name__ == "__main__":
    # `python -m mbptt_mjx.cli`: run the imported module's main, so that the commands'
    # CLIError (mbptt_mjx.cli.CLIError) is the class main catches, not __main__.CLIError
    from mbptt_mjx.cli import main as _main

    sys.exit(_main())
