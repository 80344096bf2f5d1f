"""Where the bundled data (missions, vehicles, gains) lives.

In a source checkout or an editable install it is the repository's own `missions/`,
`vehicles/` and `gains/` folders; a regular (wheel) install puts the same files under
`<prefix>/share/flatsmc/` (pyproject's data-files).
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
