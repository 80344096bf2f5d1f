"""Summarise, plot, re-emit or re-run a flight log (MCAP).

Default: a summary (duration, phases, tracking RMS/max per phase, setpoint rate and jitter, link
loss, failsafes, warnings). A truncated or damaged log (a crashed or killed flight) is read up
to the damage, with a warning saying how much was recovered.

  --plot FILE.png   paper-style figures: position vs reference, attitude, sliding surfaces, thrust
  --to URL          re-emit the vehicle's MAVLink stream (received frames) in real time
  --speed X         time scale for --to (2 = twice as fast)
  --verify          re-run the logged law on the logged inputs; setpoints must match bit for bit

Exit status: 0 ok (and --verify reproduced every step), 1 --verify found a divergence,
2 unreadable log or bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

EPILOG = """examples:
  gcs replay flight.mcap
  gcs replay flight.mcap --json | python -m json.tool
  gcs replay flight.mcap --plot flight.png
  gcs replay flight.mcap --to udpout:127.0.0.1:14550 --speed 2
  gcs replay flight.mcap --verify
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.add_argument("log", type=Path, metavar="LOG.mcap", help="flight log written by gcs fly")
    parser.add_argument("--plot", type=Path, metavar="FILE.png", help="write the flight figures")
    parser.add_argument(
        "--to",
        metavar="URL",
        help="re-emit the recorded vehicle MAVLink stream to a pymavlink URL "
        "(e.g. udpout:127.0.0.1:14550)",
    )
    parser.add_argument(
        "--speed", type=float, default=1.0, metavar="X", help="time scale for --to (default 1)"
    )
    parser.add_argument(
        "--verify", action="store_true", help="re-run the controller and compare the setpoints"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _progress(i: int, n: int) -> None:
    print(f"\rre-emitting {i}/{n} frames", end="", file=sys.stderr, flush=True)


def _escaped(obj: Any) -> Any:
    """`obj` with control characters in every string shown as escapes (a log may come from
    anyone: its texts must not drive the terminal or fake output lines)."""
    if isinstance(obj, str):
        return obj.translate(_CONTROL_ESCAPES) if not obj.isprintable() else obj
    if isinstance(obj, dict):
        return {_escaped(k): _escaped(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_escaped(v) for v in obj]
    return obj


_CONTROL_ESCAPES = {c: f"\\x{c:02x}" for c in (*range(0x20), *range(0x7F, 0xA0))}


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from gcs.errors import UserError

    try:
        # a log from anyone may hold inf/NaN where numbers belong: the summary shows them as
        # null/nan rather than numpy printing warnings on the way
        with np.errstate(all="ignore"):
            return _run(args)
    except RecursionError:
        # json's C decoder gives up on nesting deeper than the interpreter's recursion limit
        raise UserError(
            f"{args.log}: a message in the log is nested too deeply to decode"
        ) from None
    except OverflowError:
        # e.g. Infinity where the summary expects an integer (gcs/flightlog/summary.py)
        raise UserError(f"{args.log}: a message in the log holds a number out of range") from None


def _run(args: argparse.Namespace) -> int:
    from gcs.errors import UserError
    from gcs.flightlog.reader import read_log
    from gcs.flightlog.summary import format_summary, json_ready, summarize

    if not args.speed > 0:
        raise UserError(f"--speed {args.speed}: must be positive")
    try:
        log = read_log(args.log)
    except OSError as exc:
        raise UserError(f"{args.log}: cannot read: {exc.strerror or exc}") from None
    if not log.readable:
        raise UserError(log.warnings[0] if log.warnings else f"{args.log}: not a flight log")
    if not args.json:
        for w in log.warnings:
            print(f"gcs replay: warning: {_escaped(w)}", file=sys.stderr)
    summary = summarize(log)
    out: dict[str, Any] = {"summary": summary}
    if not args.json:
        print(format_summary(_escaped(summary)))
    code = 0
    if args.plot is not None:
        from gcs.flightlog.plot import plot_log

        path = plot_log(log, args.plot)
        out["plot"] = str(path)
        if not args.json:
            print(f"plot     {path}")
    if args.to is not None:
        from gcs.flightlog.replay import reemit

        res = reemit(log, args.to, args.speed, progress=None if args.json else _progress)
        out["reemit"] = res.to_json()
        if not args.json:
            print(
                f"\rre-emitted {res.frames} frames to {args.to}: {res.log_span_s:.2f} s of flight "
                f"in {res.wall_s:.2f} s (latest frame {res.max_late_ms:.2f} ms behind schedule)"
            )
    if args.verify:
        from gcs.flightlog.verify import verify_log

        ver = verify_log(log)
        out["verify"] = ver.to_json()
        if not args.json:
            print(f"verify   {'OK' if ver.ok else 'DIVERGED'}: law {ver.law}: {ver.message}")
        code = 0 if ver.ok else 1
    if args.json:
        print(json.dumps(json_ready(out), allow_nan=False, default=str))
    return code
