"""What the emulator is told: `EmulatorConfig` (the `sitl-plant` command line), its defaults and
checks. `sitl_plant.endpoint` re-exports these names (the import path users have);
`sitl_plant.assembly` builds the vehicle a configuration describes.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

from sitl_plant.ardupilot_motors import ARMING_DELAY_S
from sitl_plant.environment import NoiseConfig
from sitl_plant.link_impairment import ImpairmentConfig
from sitl_plant.personality import PERSONALITIES

DEFAULT_LISTEN = "udpin:127.0.0.1:14550"
DEFAULT_NOISE = NoiseConfig(
    pos_std_m=0.01, vel_std_m_s=0.02, att_std_rad=0.002, gyro_std_rad_s=0.005, accel_std_m_s2=0.05
)
UPTIME_RANGE_S = (120.0, 7200.0)
"""Where `boot_uptime_s=None` draws the vehicle clock at start from (minutes to hours)."""
EKF_WARMUP_DEFAULT_S = {"ardupilot": 40.0, "px4": 5.0}
"""`ekf_warmup_s=None`: ArduCopter SITL ~40 s (observed, DESIGN.md §4); PX4 SIH a few seconds
(SITL's EKF2_REQ_GPS_H = 0.5 s, see sitl_plant/estimator.py)."""

ARMING_DELAY_DEFAULT_S = {"ardupilot": ARMING_DELAY_S, "px4": 0.0}
"""`arming_delay_s=None`: ArduCopter's ARMING_DELAY_SEC (config.h, 2 s); PX4 has none."""

LENIENT_SETTINGS: MappingProxyType[str, Any] = MappingProxyType(
    {"boot_uptime_s": 0.0, "ekf_warmup_s": 0.0, "hover_param": "true", "arming_delay_s": 0.0}
)
"""The settings that reproduce the emulator before it was made as hard as the autopilots
(issue 10): vehicle clock at 0, estimator ready at start, hover parameter = the true hover
thrust, ArduCopter's motors live at arming (no ARMING_DELAY_SEC).
`EmulatorConfig(**LENIENT_SETTINGS, ...)` for clients that cannot cope yet; everything else
hardened (ground physics, spool-up, land detectors, angle boost) is fidelity, not an option,
and stays on."""


class EmulatorError(ValueError):
    """Bad emulator configuration (one-line message)."""


@dataclass(frozen=True)
class EmulatorConfig:
    """Everything `sitl-plant` can be told on its command line."""

    listen: str = DEFAULT_LISTEN
    autopilot: str = "px4"
    vehicle: str = "ardrone"
    lockstep: bool = False
    lockstep_rate_hz: float = 100.0
    speed: float = 1.0
    perturb_mass_pct: float = 0.0
    perturb_inertia_pct: float = 0.0
    noise: bool = False
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wind_turbulence_m_s: float = 0.0
    uplink: ImpairmentConfig = field(default_factory=ImpairmentConfig)
    downlink: ImpairmentConfig = field(default_factory=ImpairmentConfig)
    params: tuple[tuple[str, float], ...] = ()
    seed: int = 0
    physics_rate_hz: float = 1000.0
    model: str = "full"
    sysid: int = 1
    compid: int = 1
    log_path: str | None = None  # MCAP truth + wire log (sitl_plant/truth_log.py)
    log_rate_hz: float = 50.0  # truth samples per vehicle second
    # Vehicle clock (s since boot) at emulator start; None = drawn from the seed in
    # UPTIME_RANGE_S (a vehicle that has been up for minutes to hours, never 0).
    boot_uptime_s: float | None = None
    # Vehicle s after start before the estimator has a position (and, with GPS, an EKF origin);
    # None = the personality's default (EKF_WARMUP_DEFAULT_S).
    ekf_warmup_s: float | None = None
    gps: bool = True  # False: motion capture, the EKF origin only from SET_GPS_GLOBAL_ORIGIN
    # MPC_THR_HOVER / MOT_THST_HOVER: "configured" (nominal vehicle) or "true" (the truth's).
    hover_param: Literal["configured", "true"] = "configured"
    estimator_error: bool = False  # correlated position/velocity/heading errors (estimator.py)
    # ArduCopter ARMING_DELAY_SEC: vehicle s after arming with the motors held off (interlock
    # off, ArduCopter/motors.cpp); None = ARMING_DELAY_DEFAULT_S (2 s; PX4 has none: 0 only).
    arming_delay_s: float | None = None
    battery_sag_pct_per_min: float = 0.0  # thrust per command lost per armed minute
    # MAVLink 2 signing key file (sitl_plant/link_signing.py); None: no key until SETUP_SIGNING.
    # Only the path is kept here (this config goes into the log's metadata), never the key.
    signing_key_file: str | None = None

    def __post_init__(self) -> None:
        if self.autopilot not in PERSONALITIES:
            raise EmulatorError(f"autopilot {self.autopilot!r}: expected px4 or ardupilot")
        if not (math.isfinite(self.lockstep_rate_hz) and 0.0 < self.lockstep_rate_hz <= 10_000):
            raise EmulatorError(f"lockstep rate {self.lockstep_rate_hz!r} Hz: need 0 < rate <= 1e4")
        if not (math.isfinite(self.speed) and self.speed > 0.0):
            raise EmulatorError(f"speed {self.speed!r}: must be > 0")
        for name, pct in (("mass", self.perturb_mass_pct), ("inertia", self.perturb_inertia_pct)):
            if not (math.isfinite(pct) and pct > -90.0):
                raise EmulatorError(f"perturb-{name} {pct!r} %: must be > -90")
        if not (math.isfinite(self.log_rate_hz) and 0.0 < self.log_rate_hz <= 10_000):
            raise EmulatorError(f"log rate {self.log_rate_hz!r} Hz: need 0 < rate <= 1e4")
        up = self.boot_uptime_s
        if up is not None and not (math.isfinite(up) and 0.0 <= up <= 1e7):
            raise EmulatorError(f"uptime {up!r} s: need 0 <= s <= 1e7")
        w = self.ekf_warmup_s
        if w is not None and not (math.isfinite(w) and 0.0 <= w <= 86_400.0):
            raise EmulatorError(f"ekf warm-up {w!r} s: need 0 <= s <= 86400")
        if self.hover_param not in ("configured", "true"):
            raise EmulatorError(f"hover param {self.hover_param!r}: expected configured or true")
        d = self.arming_delay_s
        if d is not None and not (math.isfinite(d) and 0.0 <= d <= 60.0):
            raise EmulatorError(f"arming delay {d!r} s: need 0 <= s <= 60")
        if d and self.autopilot != "ardupilot":
            raise EmulatorError(f"arming delay {d!r} s: ArduCopter only (PX4 has none)")
        sag = self.battery_sag_pct_per_min
        if not (math.isfinite(sag) and 0.0 <= sag <= 100.0):
            raise EmulatorError(f"battery sag {sag!r} %/min: need 0 <= pct <= 100")
        parse_url(self.listen)

    @property
    def lockstep_period_ns(self) -> int:
        return round(1e9 / self.lockstep_rate_hz)

    def uptime_s(self) -> float:
        """The vehicle clock at start (s): the configured one, else drawn from the seed."""
        if self.boot_uptime_s is not None:
            return self.boot_uptime_s
        return random.Random(f"uptime:{self.seed}").uniform(*UPTIME_RANGE_S)

    def warmup_s(self) -> float:
        """Estimator warm-up (s after start): the configured one, else the personality's."""
        if self.ekf_warmup_s is not None:
            return self.ekf_warmup_s
        return EKF_WARMUP_DEFAULT_S[self.autopilot]

    def motor_arming_delay_s(self) -> float:
        """ArduCopter's arming delay (s): the configured one, else the personality's."""
        if self.arming_delay_s is not None:
            return self.arming_delay_s
        return ARMING_DELAY_DEFAULT_S[self.autopilot]


def parse_url(url: str) -> tuple[str, str, int]:
    """Split a pymavlink-style URL ("udpin:HOST:PORT", "udpout:...", "tcpin:...")."""
    scheme, _, rest = url.partition(":")
    host, _, port_s = rest.rpartition(":")
    if scheme not in ("udpin", "udpout", "tcpin") or not host:
        raise EmulatorError(f"listen URL {url!r}: expected udpin:|udpout:|tcpin:HOST:PORT")
    try:
        port = int(port_s)
    except ValueError:
        raise EmulatorError(f"listen URL {url!r}: port {port_s!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise EmulatorError(f"listen URL {url!r}: port {port} out of range")
    return scheme, host, port
