"""Structure-aware TOML: the bundled missions, vehicles and gains with hostile values in them.

A mutated document keeps the shape the loaders expect (tables, keys, arrays of tables), so the
loaders' checks run rather than the TOML parser rejecting everything; then values are replaced
(NaN, inf, huge, negative, wrong type, control characters, deep or huge arrays), keys dropped
or added, and sometimes the text itself is cut, padded past the size bound, or given bytes
that are not UTF-8.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path
from typing import Any

from fuzz.choices import Choices

ROOT = Path(__file__).resolve().parents[1]

_HOSTILE_SCALARS: tuple[Any, ...] = (
    math.nan,
    math.inf,
    -math.inf,
    0,
    0.0,
    -0.0,
    -1,
    -1.0,
    1e-300,
    1e308,
    2**63 - 1,
    10**400,
    -(2**63),
    True,
    "",
    "\x1b[31mred\x1b[0m",
    "line\nbreak",
    "ardrone",
    "x500",
    "../vehicles/ardrone.toml",
    "/dev/zero",
    "/dev/stdin",
    "/nonexistent/v.toml",
    "fixed",
    "trajectory",
    "waypoints",
    "bezier",
    "snap",
    "free",
    "takeoff",
    "absolute",
    "boundary",
)


def seed_documents() -> dict[str, list[dict[str, Any]]]:
    """The bundled files of each kind, parsed (the mutation starting points)."""
    kinds = {"mission": "missions", "vehicle": "vehicles", "gains": "gains"}
    out: dict[str, list[dict[str, Any]]] = {}
    for kind, folder in kinds.items():
        docs = [tomllib.loads(p.read_text()) for p in sorted((ROOT / folder).glob("*.toml"))]
        out[kind] = docs
    return out


def mutate(ch: Choices, doc: dict[str, Any]) -> dict[str, Any]:
    """A copy of `doc` with 1-4 hostile changes at random places in its tree."""
    doc = copy.deepcopy(doc)
    for _ in range(1 + ch.below(4)):
        _mutate_once(ch, doc)
    return doc


def _mutate_once(ch: Choices, doc: dict[str, Any]) -> None:
    parent: Any = doc
    key: Any = None
    while True:  # walk down to a random node
        node = parent if key is None else parent[key]
        if isinstance(node, dict) and node and not ch.chance(25):
            parent, key = node, ch.pick(sorted(node))
        elif isinstance(node, list) and node and not ch.chance(40):
            parent, key = node, ch.below(len(node))
        else:
            break
    if key is None:
        doc[_unknown_key(ch)] = _hostile_value(ch, 0)
        return
    op = ch.below(10)
    if op == 0 and isinstance(parent, dict):
        del parent[key]
    elif op == 1 and isinstance(parent, dict):
        parent[_unknown_key(ch)] = _hostile_value(ch, 0)
    elif op == 2 and isinstance(parent[key], list):
        items = parent[key]
        parent[key] = (items * (1 + ch.below(3000 // max(len(items), 1))))[:5000]  # many
    else:
        parent[key] = _hostile_value(ch, 0)


def _unknown_key(ch: Choices) -> str:
    return ch.pick(("x", "mass_kg", "vehicle", "type", "poles_rad_s", "k" * 200, "ü", "a b"))


def _hostile_value(ch: Choices, depth: int) -> Any:
    kind = ch.below(9)
    if kind <= 3 or depth > 3:
        return ch.pick(_HOSTILE_SCALARS)
    if kind == 4:
        return [_hostile_value(ch, depth + 1) for _ in range(ch.below(5))]
    if kind == 5:
        return {"x": _hostile_value(ch, depth + 1)}
    if kind == 6:  # a plausible vector with one hostile entry
        vec: list[Any] = [1.0, 2.0, -3.0]
        vec[ch.below(3)] = ch.pick(_HOSTILE_SCALARS)
        return vec[: 2 + ch.below(2)]
    if kind == 7:
        return [[float(i), float(-i), -1.0] for i in range(ch.below(8000))]  # huge point lists
    return Nested(1 + ch.below(5000))  # deep nesting (parser recursion)


class Nested:
    """An array nested `depth` deep, written as text (building it would recurse here too)."""

    def __init__(self, depth: int) -> None:
        self.depth = depth


# --------------------------------------------------------------------------- a TOML writer
def dumps(doc: dict[str, Any]) -> str:
    """TOML text for `doc` (tables, arrays of tables, inline values; enough for the seeds)."""
    lines: list[str] = []
    _table(lines, doc, [])
    return "\n".join(lines) + "\n"


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _table(lines: list[str], table: dict[str, Any], path: list[str]) -> None:
    subs = []
    for k, v in table.items():
        if isinstance(v, dict) or _is_table_array(v):
            subs.append((k, v))
        else:
            lines.append(f"{_key(k)} = {_inline(v)}")
    for k, v in subs:
        name = ".".join(_key(p) for p in [*path, k])
        if isinstance(v, dict):
            lines.append(f"[{name}]")
            _table(lines, v, [*path, k])
        else:
            for item in v:
                lines.append(f"[[{name}]]")
                _table(lines, item, [*path, k])


def _key(k: str) -> str:
    if k and all(c.isascii() and (c.isalnum() or c in "_-") for c in k):
        return k
    return _string(k)


def _string(s: str) -> str:
    out = ['"']
    for c in s:
        if c in '"\\':
            out.append("\\" + c)
        elif ord(c) < 0x20 or ord(c) == 0x7F:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(c)
    out.append('"')
    return "".join(out)


def _inline(v: Any) -> str:
    if isinstance(v, Nested):
        return "[" * v.depth + "1" + "]" * v.depth
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list):
        return "[" + ", ".join(_inline(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_inline(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def mangle_text(ch: Choices, text: bytes, size_bound: int) -> bytes:
    """Text-level damage: cut, invalid UTF-8, a BOM, NUL bytes, or padding past the bound."""
    kind = ch.below(5)
    if kind == 0 and text:
        return text[: ch.below(len(text))]
    if kind == 1:
        at = ch.below(len(text) + 1)
        return text[:at] + ch.pick((b"\xff\xfe", b"\xc3\x28", b"\x00", b"\xed\xa0\x80")) + text[at:]
    if kind == 2:
        return b"\xef\xbb\xbf" + text
    if kind == 3:
        return text + b"# " + b"x" * (size_bound + 1) + b"\n"
    return text.replace(b"=", b"==", 1)
