"""Reading the project's TOML inputs (vehicles, gains, missions) with one-line errors.

Every loader needs the same outcomes turned into a `UserError` naming the file: not found, not
a regular file, too large, unreadable, not UTF-8, not valid TOML, nested too deeply. Keeping
them here keeps the wording identical everywhere.

These files may come from anyone (a mission shared on a forum, a vehicle file from another
lab), so reading one is bounded: at most `MAX_TOML_BYTES`, only from a regular file (a path
like /dev/zero or a FIFO would otherwise be read forever), and TOML's own recursion limited
by the parser's (a deeply nested array is an error, not a crash). TOML carries data only:
nothing in a file is executed, imported or evaluated. Values quoted in errors go through
`short_repr`, so an error stays one bounded, printable line whatever the file holds.
"""

from __future__ import annotations

import contextlib
import math
import os
import reprlib
import stat
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

from gcs.errors import UserError

MAX_TOML_BYTES = 1 << 20
"""1 MiB. The bundled files are 1-4 KiB and a 1,000-waypoint mission is about 70 KiB; past
1 MiB the parse alone takes most of a second and the file is not a hand-written input."""

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxtuple = 3, 6, 6, 6
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 48, 48, 40


def short_repr(value: object) -> str:
    """repr(value) cut to a few dozen characters (nested and long values elided with ...);
    control characters are escaped, as repr does."""
    return _REPR.repr(value)


def key_text(key: str) -> str:
    """A table key as errors show it: itself if short and printable, else `short_repr`."""
    return key if len(key) <= 48 and key.isprintable() else short_repr(key)


def has_control_chars(text: str) -> bool:
    """True if `text` holds C0/C1 control characters other than tab (newlines, ESC...):
    names and descriptions are printed, and an escape sequence there would drive the terminal."""
    return any((ord(c) < 0x20 and c != "\t") or 0x7F <= ord(c) < 0xA0 for c in text)


def as_float(value: int | float) -> float:
    """A TOML number as a float; an integer beyond the float range (TOML integers are
    unbounded in tomllib) becomes +-inf, so the callers' finiteness checks refuse it."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


@contextlib.contextmanager
def open_regular(path: Path) -> Iterator[BinaryIO | None]:
    """`path` opened for reading if it is a regular file, else None. Opened non-blocking and
    checked on the open descriptor: opening a FIFO for reading would otherwise wait forever for
    a writer, and a device such as /dev/zero never ends."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        yield None
        return
    with os.fdopen(fd, "rb") as fh:
        yield fh


def read_bounded(path: Path, what: str, limit: int = MAX_TOML_BYTES) -> bytes:
    """The bytes of the regular file `path`, at most `limit` of them, else a UserError."""
    try:
        with open_regular(path) as fh:
            if fh is None:
                raise UserError(f"{path}: cannot read {what} file: not a regular file")
            data = fh.read(limit + 1)
    except FileNotFoundError:
        raise UserError(f"{path}: {what} file not found") from None
    except IsADirectoryError:
        raise UserError(f"{path}: cannot read {what} file: not a regular file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read {what} file: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise UserError(f"{path}: cannot read {what} file: larger than {limit // 1024} KiB")
    return data


def load_toml(path: Path, what: str) -> dict[str, Any]:
    """Parse the TOML file at `path`; `what` names its kind in errors ("vehicle", "gains", ...)."""
    return load_toml_text(path, what)[1]


def load_toml_text(path: Path, what: str) -> tuple[str, dict[str, Any]]:
    """Like `load_toml`, also returning the file's text (for callers that record it)."""
    data = read_bounded(path, what)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{path}: cannot read {what} file: not UTF-8 (byte {exc.start})") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: invalid TOML: {exc}") from None
    except RecursionError:
        raise UserError(f"{path}: invalid TOML: arrays or tables nested too deeply") from None
