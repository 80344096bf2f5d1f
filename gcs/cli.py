"""The `gcs` command line: dispatches to the subcommands in `gcs.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from gcs import __version__
from gcs.errors import UserError
from gcs.interrupts import Terminated, terminations_raise

# (subcommand, module in gcs.commands, one-line help). Order is the order shown in --help.
SUBCOMMANDS: tuple[tuple[str, str, str], ...] = (
    ("fly", "fly", "fly a mission offboard over MAVLink (default: the built-in emulator)"),
    ("plan", "plan", "plan a mission's trajectory and check it is feasible"),
    ("replay", "replay", "summarise, plot, re-emit or re-run a flight log"),
    ("paper", "paper", "reproduce the paper's section V in-process, every law"),
    ("sweep", "sweep", "robustness campaigns: thousands of in-process flights as distributions"),
    ("bench", "bench", "run the performance suite (same as python -m benchmarks)"),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gcs",
        description="flatsmc ground station: flatness-based sliding-mode offboard control.",
        epilog="example: gcs fly            # fly the paper mission against the built-in emulator",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"flatsmc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, module_name, help_text in SUBCOMMANDS:
        module = importlib.import_module(f"gcs.commands.{module_name}")
        p = sub.add_parser(
            name,
            help=help_text,
            description=module.__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        # SIGTERM / SIGHUP end a command like Ctrl-C: cleanups run, logs are finished
        with terminations_raise():
            code: int = args._run(args)
    except UserError as exc:
        print(f"gcs {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except Terminated as exc:
        print(f"gcs {args.command}: terminated by {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"gcs {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`gcs replay LOG | head`): not an error of ours, no traceback
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return code


if __name__ == "__main__":
    sys.exit(main())
