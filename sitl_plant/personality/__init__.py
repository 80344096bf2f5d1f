"""Autopilot personalities of the emulator: PX4 and ArduPilot Copter."""

from __future__ import annotations

from sitl_plant.personality.ardupilot import ArduPilotPersonality
from sitl_plant.personality.base import Personality
from sitl_plant.personality.px4 import Px4Personality

PERSONALITIES: dict[str, type[Personality]] = {
    "px4": Px4Personality,
    "ardupilot": ArduPilotPersonality,
}

__all__ = ["PERSONALITIES", "ArduPilotPersonality", "Personality", "Px4Personality"]
