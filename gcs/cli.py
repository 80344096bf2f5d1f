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


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; with `only` (a subcommand name), only that subcommand's module
    is imported and gets its options: the others are listed with their help line alone.

    `gcs fly` must not pay for importing `gcs bench`'s harness or `gcs paper`'s figures (issue
    18: start-up); `gcs --help` lists every subcommand from SUBCOMMANDS without importing any."""
    parser = argparse.ArgumentParser(
        prog="gcs",
        description="flatsmc ground station: flatness-based sliding-mode offboard control.",
        epilog="example: gcs fly            # fly the paper mission against the built-in emulator",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"flatsmc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    names = {name for name, _, _ in SUBCOMMANDS}
    for name, module_name, help_text in SUBCOMMANDS:
        if only in names and name != only:
            sub.add_parser(name, help=help_text, description=help_text)
            continue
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


def chosen_subcommand(argv: Sequence[str]) -> str | None:
    """The subcommand named on a command line (the first word that is not an option; `gcs`
    itself has options without values only), None when there is none."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    words = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(only=chosen_subcommand(words))
    args = parser.parse_args(words)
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
