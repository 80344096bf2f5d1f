"""The shipped Foxglove layout (`docs/foxglove/flatsmc.json`) shows data from a real flight log.

One real `gcs fly --lockstep` (smc2, PX4 personality of the built-in emulator) writes an MCAP
log, read back with the `mcap` library. Every panel of the layout is placed in its layout tree,
and every topic and message path a panel names resolves, in that log, to messages of the
schema the panel needs (3D: foxglove scene/pose/transform; Log: foxglove.Log) or to finite
numbers (Plot), so nobody opens the layout to empty panels after a channel is renamed.
"""

from __future__ import annotations

import json
import math
import re
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from gcs.cli import main

pytestmark = pytest.mark.integration

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "flatsmc.json"
SCHEMAS_3D = {
    "foxglove.FrameTransform",
    "foxglove.PoseInFrame",
    "foxglove.SceneUpdate",
}


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[str, list[Any]]]:
    """topic -> (schema name, decoded JSON messages) of one real lockstep flight."""
    path = tmp_path_factory.mktemp("foxglove") / "flight.mcap"
    argv = ["fly", "--lockstep", "--law", "smc2", "--autopilot", "px4", "--rate", "100",
            "--log", str(path), "--no-status", "--json"]  # fmt: skip
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "argv", ["gcs", *argv])
        assert main(argv) == 0
    out: dict[str, tuple[str, list[Any]]] = {}
    seen: defaultdict[str, list[Any]] = defaultdict(list)
    names: dict[str, str] = {}
    with path.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            names[channel.topic] = schema.name if schema is not None else ""
            seen[channel.topic].append(json.loads(message.data))
    for topic, messages in seen.items():
        out[topic] = (names[topic], messages)
    return out


def _panels(tree: Any) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return _panels(tree["first"]) + _panels(tree["second"])


def _resolve(topics: set[str], path: str) -> tuple[str, list[str | int]]:
    """Split a Foxglove message path `/topic.field.sub[0]` into (topic, [field, ..., index])."""
    topic = max((t for t in topics if path == t or path.startswith(t + ".")), key=len, default="")
    assert topic, f"message path {path!r}: no such topic in the log"
    steps: list[str | int] = []
    for part in path[len(topic) + 1 :].split("."):
        name, *indices = re.split(r"\[(\d+)\]", part)
        steps.append(name)
        steps += [int(i) for i in indices if i != ""]
    return topic, steps


def _value(message: Any, steps: list[str | int]) -> Any:
    for step in steps:
        if isinstance(step, int):
            if not isinstance(message, list) or step >= len(message):
                return None
        elif not isinstance(message, dict) or step not in message:
            return None
        message = message[step]
    return message


def test_layout_panels_are_all_placed_and_all_configured() -> None:
    layout = json.loads(LAYOUT.read_text())
    placed = _panels(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"])
    kinds = {panel.split("!")[0] for panel in placed}
    assert kinds == {"3D", "Plot", "Log"}


def test_every_topic_and_message_path_has_data(
    flight_log: dict[str, tuple[str, list[Any]]],
) -> None:
    layout = json.loads(LAYOUT.read_text())
    topics = set(flight_log)
    plotted = 0
    for panel, config in layout["configById"].items():
        kind = panel.split("!")[0]
        if kind == "3D":
            for topic in config["topics"]:
                schema, messages = flight_log.get(topic, ("", []))
                assert messages and schema in SCHEMAS_3D, f"{panel}: {topic} ({schema})"
            assert config["followTf"] == "map"  # z-up display frame (docs/logging.md)
        elif kind == "Log":
            schema, messages = flight_log.get(config["topicToRender"], ("", []))
            assert messages and schema == "foxglove.Log", f"{panel}: {config['topicToRender']}"
        elif kind == "Plot":
            for series in config["paths"]:
                topic, steps = _resolve(topics, series["value"])
                values = [_value(m, steps) for m in flight_log[topic][1]]
                finite = [v for v in values if isinstance(v, float | int) and math.isfinite(v)]
                assert len(finite) > 100, f"{panel}: {series['value']} has no data"
                plotted += 1
    assert plotted >= 14  # position error 3, sliding surfaces 3, attitude 6, thrust 2
