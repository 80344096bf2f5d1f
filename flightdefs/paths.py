"""Where the bundled data (missions, vehicles, gains) lives, and how a vehicle argument resolves.

In a source checkout or an editable install it is the repository's own `missions/`,
`vehicles/` and `gains/` folders; a regular (wheel) install puts the same files under
`<prefix>/share/flatsmc/` (pyproject's data-files). The ground station and the emulator both
take `--vehicle NAME|FILE`, and must read it the same way: hence one function here.
"""

from __future__ import annotations

import sys
from pathlib import Path

_SOURCE_ROOT = Path(__file__).resolve().parents[1]


def bundled_data_dir(name: str) -> Path:
    """The bundled data folder `name` ("missions", "vehicles" or "gains")."""
    in_source = _SOURCE_ROOT / name
    if in_source.is_dir():
        return in_source
    return Path(sys.prefix) / "share" / "flatsmc" / name


BUNDLED_VEHICLES_DIR = bundled_data_dir("vehicles")


def resolve_vehicle_path(name_or_path: str | Path, base_dir: Path = Path()) -> Path:
    """Where a vehicle argument points.

    A bare name (no directory part, no suffix) that is not an existing file under `base_dir` is
    a bundled vehicle, `vehicles/NAME.toml` ("ardrone", "x500"); anything else is a path to a
    TOML file, taken relative to `base_dir` (the working directory by default).
    """
    path = Path(name_or_path)
    if len(path.parts) == 1 and not path.suffix and not (base_dir / path).is_file():
        return BUNDLED_VEHICLES_DIR / f"{path}.toml"
    return base_dir / path
