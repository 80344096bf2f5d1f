"""Reading the project's TOML inputs (vehicles, gains, missions) with one-line errors.

Every loader needs the same three outcomes turned into a `UserError` naming the file: not
found, unreadable, not valid TOML. Keeping them here keeps the wording identical everywhere.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from gcs.errors import UserError


def load_toml(path: Path, what: str) -> dict[str, Any]:
    """Parse the TOML file at `path`; `what` names its kind in errors ("vehicle", "gains", ...)."""
    return load_toml_text(path, what)[1]


def load_toml_text(path: Path, what: str) -> tuple[str, dict[str, Any]]:
    """Like `load_toml`, also returning the file's text (for callers that record it)."""
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise UserError(f"{path}: {what} file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read {what} file: {exc}") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: invalid TOML: {exc}") from None
