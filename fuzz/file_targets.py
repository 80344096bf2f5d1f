"""Untrusted files under fuzz: the TOML loaders and the MCAP reader behind `gcs replay`.

Oracle for every file: the loader returns, or fails with the project's one-line error (a
`UserError`, or the emulator's `PlantConfigError`) whose text is a single printable line of
bounded length; anything else (another exception, a traceback, a multi-line or escape-laden
message, an input that runs past the hang limit) is a finding. `gcs replay` is called through
its command line (`gcs.cli.main`), so the exit code and what reaches stderr are checked too.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import tempfile
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fuzz.choices import Choices
from fuzz.link_targets import Finding
from fuzz.mcap_gen import McapMutator
from fuzz.toml_gen import dumps, mangle_text, mutate, seed_documents

MAX_ERROR_CHARS = 1000
"""Longest one-line error accepted (a path, a key, a shortened value and the reason)."""


def check_error_line(text: str, what: str) -> None:
    """Raise Finding unless `text` is one printable line of at most MAX_ERROR_CHARS."""
    if not text or len(text) > MAX_ERROR_CHARS:
        raise Finding(f"{what}: error of {len(text)} characters: {text[:300]!r}")
    bad = [c for c in text if not c.isprintable()]
    if bad:
        raise Finding(f"{what}: error with unprintable characters {bad[:5]!r}: {text[:300]!r}")


class _TempDir:
    def __init__(self) -> None:
        self._dir = tempfile.TemporaryDirectory(prefix="flatsmc-fuzz-")
        self.path = Path(self._dir.name)
        weakref.finalize(self, self._dir.cleanup)


def _preload(*modules: str) -> None:
    """Import the modules a target calls now, while the engine may be instrumenting imports
    (atheris only instruments modules imported inside its context; the loaders import lazily)."""
    for name in modules:
        importlib.import_module(name)


class TomlTarget:
    """Mission, vehicle (controller and plant side), gains and parameter TOML files."""

    def __init__(self) -> None:
        from gcs import toml_files

        _preload("gcs.mission", "gcs.vehicle_model", "gcs.laws", "sitl_plant.params")

        self.seeds = seed_documents()
        self.tmp = _TempDir()
        self.size_bound = getattr(toml_files, "MAX_TOML_BYTES", 1 << 20)
        self.loaded = 0
        self.refused = 0

    def genuine_check(self) -> None:
        return None

    def one_input(self, data: bytes) -> int:
        ch = Choices(data)
        kind = ch.pick(("mission", "mission", "vehicle", "plant", "gains"))
        seed_kind = "vehicle" if kind == "plant" else kind
        doc = mutate(ch, ch.pick(self.seeds[seed_kind]))
        if kind == "mission" and ch.chance(30):
            vehicle = mutate(ch, ch.pick(self.seeds["vehicle"]))
            (self.tmp.path / "vehicle.toml").write_bytes(dumps(vehicle).encode())
            mission = doc.get("mission")
            if isinstance(mission, dict):
                mission["vehicle"] = "vehicle.toml"
        text = dumps(doc).encode("utf-8", "surrogatepass")
        if ch.chance(15):
            text = mangle_text(ch, text, self.size_bound)
        path = self.tmp.path / f"{kind}.toml"
        path.write_bytes(text)
        self._load(kind, path)
        return 1

    def _every_law(self, path: Path) -> None:
        from gcs.laws import LAW_NAMES, make_law
        from gcs.vehicle_model import load_controller_model

        model = load_controller_model("ardrone")
        for name in LAW_NAMES:
            make_law(name, model, path)

    def _load(self, kind: str, path: Path) -> None:
        from gcs.errors import UserError
        from gcs.mission import load_mission
        from gcs.vehicle_model import load_controller_model
        from sitl_plant.params import PlantConfigError, load_plant_params

        loaders: dict[str, Callable[[Path], Any]] = {
            "mission": lambda p: load_mission(p).feasibility(),  # what `gcs plan` does
            "vehicle": load_controller_model,
            "plant": load_plant_params,
            "gains": self._every_law,  # what `gcs fly --gains FILE` does, for each law
        }
        try:
            loaders[kind](path)
        except (UserError, PlantConfigError) as exc:
            check_error_line(str(exc), f"{kind} loader")
            self.refused += 1
            return
        self.loaded += 1


class McapTarget:
    """`gcs replay LOG --json` (and sometimes `--verify`) on mutated real flight logs."""

    def __init__(self) -> None:
        _preload(
            "gcs.cli",
            "gcs.commands.replay",
            "gcs.flightlog.summary",
            "gcs.flightlog.verify",
            "gcs.flightlog.replay",
        )
        from gcs.cli import build_parser

        build_parser()  # imports every subcommand module
        self.mutator = McapMutator()
        self.tmp = _TempDir()
        self.codes: dict[int, int] = {}

    def genuine_check(self) -> None:
        return None

    def one_input(self, data: bytes) -> int:
        from gcs.cli import main

        ch = Choices(data)
        raw = self.mutator.make(ch)
        path = self.tmp.path / "log.mcap"
        path.write_bytes(raw)
        as_json = ch.chance(70)
        argv = ["replay", str(path), *(["--json"] if as_json else [])]
        if ch.chance(8):
            argv.append("--verify")
        if ch.chance(10):
            self._reemit_frames(path)
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(argv)
        self.codes[code] = self.codes.get(code, 0) + 1
        if code not in (0, 1, 2):
            raise Finding(f"gcs replay exited {code}")
        for line in err.getvalue().splitlines():
            if not line.startswith("gcs replay: "):
                raise Finding(f"gcs replay wrote a stray stderr line: {line[:300]!r}")
            check_error_line(line, "gcs replay")
        if code in (0, 1) and as_json:
            try:
                json.loads(out.getvalue())
            except ValueError as exc:
                raise Finding(f"gcs replay --json printed no JSON object: {exc}") from None
        for line in out.getvalue().splitlines():
            if not line.isprintable():
                raise Finding(f"gcs replay printed control characters: {line[:300]!r}")
        return 1

    def _reemit_frames(self, path: Path) -> None:
        """The decoding half of `gcs replay --to` (the frames it would send), without a socket."""
        from gcs.flightlog.reader import read_log
        from gcs.flightlog.replay import vehicle_frames

        vehicle_frames(read_log(path))
