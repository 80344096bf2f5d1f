"""The emulator's MAVLink endpoint: sockets, parsing, link impairment and the vehicle clock.

`Emulator(EmulatorConfig(...))` owns a `Simulator` (physics + inner loops), a personality
(PX4 or ArduPilot behaviour) and one MAVLink link (udpin:, udpout: or tcpin:). Two clocks:

- lockstep: vehicle time advances only when a setpoint (SET_ATTITUDE_TARGET,
  SET_POSITION_TARGET_LOCAL_NED, SET_ACTUATOR_CONTROL_TARGET) or a SYSTEM_TIME arrives; each
  advances exactly one period 1/lockstep_rate_hz after the setpoint is applied, then the telemetry
  due in that period is sent. Everything else is answered at once without advancing time.
- real time: the vehicle clock follows the wall clock times `speed`.

Malformed input never stops the loop: each datagram and each message is handled inside its
own exception guard, and the parser runs in pymavlink's robust mode.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import os
import random
import selectors
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl_plant.ardupilot_motors import ARMING_DELAY_S
from sitl_plant.environment import NoiseConfig, WindConfig
from sitl_plant.estimator import Estimator, EstimatorConfig
from sitl_plant.lifecycle import StopSignals, die_with_parent
from sitl_plant.link_impairment import ImpairedLink, ImpairmentConfig
from sitl_plant.link_signing import EmulatorSigning
from sitl_plant.params import PlantParams, load_plant_params
from sitl_plant.personality import PERSONALITIES, Personality
from sitl_plant.personality.base import TICK_MESSAGES, emulator_param_specs
from sitl_plant.personality.telemetry import GPS_FIELD_LLA
from sitl_plant.routing import PeerTable
from sitl_plant.simulator import Simulator
from sitl_plant.vehicle_clock import RealtimeClock
from sitl_plant.wire_pack import FramePacker

if TYPE_CHECKING:
    from flightdefs.mavlink_signing import SigningKey
    from sitl_plant.truth_log import TruthLog

DEFAULT_LISTEN = "udpin:127.0.0.1:14550"
DEFAULT_NOISE = NoiseConfig(
    pos_std_m=0.01, vel_std_m_s=0.02, att_std_rad=0.002, gyro_std_rad_s=0.005, accel_std_m_s2=0.05
)
LOCKSTEP_TICKS = TICK_MESSAGES | {"SYSTEM_TIME"}
MSG_ID_SYSTEM_TIME = mavlink.MAVLINK_MSG_ID_SYSTEM_TIME  # also a lockstep GCS's end-of-tick marker
CATCH_UP_SLICE_NS = 4_000_000  # real time: backlog caught up per slice (one control period)
REALTIME_REBASE_S = 5.0  # wall: a longer stall holds the vehicle clock instead of catching up
_STARTUP_PARAMS = ("SIM_MASS_PCT", "SIM_INERTIA_PCT", "SIM_NOISE", "SIM_WIND_N", "SIM_WIND_E")
DATAGRAM_MAX_BYTES = 1472
"""A burst's frames share UDP datagrams of whole frames up to this size (Ethernet's MTU minus
the IP and UDP headers), as ArduPilot SITL's UDP ports do (`libraries/AP_HAL_SITL/
UARTDriver.cpp`: `mavlink_packetise`, "keep as a single UDP packet"): one send per burst
instead of one per frame (issue 18). Receivers parse byte streams, so frames are unchanged."""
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


class _Transport:
    """One MAVLink link over a socket; `poll` returns received chunks, `send` writes bytes."""

    def __init__(self, url: str) -> None:
        self.scheme, host, port = parse_url(url)
        self.host = host
        self._peer: tuple[str, int] | None = None
        self._peers = PeerTable()  # udpin: every ground station that has sent us something
        self._client: socket.socket | None = None
        self._queued: list[tuple[tuple[tuple[str, int], ...], bytearray]] = []
        self.sel = selectors.DefaultSelector()
        try:
            if self.scheme == "tcpin":
                self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self.sock.bind((host, port))
                self.sock.listen(1)
            else:
                self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
                if self.scheme == "udpin":
                    self.sock.bind((host, port))
                else:
                    self.sock.bind(
                        ("0.0.0.0" if host not in ("127.0.0.1", "localhost") else host, 0)
                    )
                    self._peer = (host, port)
        except OSError as exc:
            raise EmulatorError(f"listen URL {url!r}: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.sel.register(self.sock, selectors.EVENT_READ)
        bound_port = self.sock.getsockname()[1] if self.scheme != "udpout" else port
        self.url = f"{self.scheme}:{host}:{bound_port}"

    def poll(self, timeout_s: float) -> list[tuple[bytes, tuple[str, int] | None]]:
        """(datagram or TCP chunk, its sender for udpin, else None) received within timeout."""
        chunks: list[tuple[bytes, tuple[str, int] | None]] = []
        for key, _ in self.sel.select(max(0.0, timeout_s)):
            sock = key.fileobj
            assert isinstance(sock, socket.socket)
            if sock is self.sock and self.scheme == "tcpin":
                self._accept()
                continue
            self._drain(sock, chunks)
        return chunks

    def _accept(self) -> None:
        try:
            client, _ = self.sock.accept()
        except OSError:
            return
        if self._client is not None:
            self._close_client()
        client.setblocking(False)
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._client = client
        self.sel.register(client, selectors.EVENT_READ)

    def _close_client(self) -> None:
        if self._client is not None:
            with contextlib.suppress(Exception):
                self.sel.unregister(self._client)
            with contextlib.suppress(OSError):
                self._client.close()
            self._client = None

    def adopt(self, addr: tuple[str, int] | None, datagram: bytes) -> None:
        """udpin: `addr` (the sender of an accepted datagram) is a ground station from now on:
        the latest peer, and a channel of the routing table, which learns the system ids it
        sends from (`sitl_plant/routing.py`)."""
        if addr is not None and self.scheme == "udpin":
            self._peer = addr
            self._peers.heard(addr, datagram, time.monotonic())

    def _drain(
        self, sock: socket.socket, chunks: list[tuple[bytes, tuple[str, int] | None]]
    ) -> None:
        for _ in range(1000):
            addr: tuple[str, int] | None = None
            try:
                if self.scheme == "tcpin":
                    data = sock.recv(65536)
                    if not data:
                        self._close_client()
                        return
                else:
                    data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                if self.scheme == "tcpin":
                    self._close_client()
                return  # e.g. ICMP port unreachable surfacing on UDP: keep serving
            chunks.append((data, addr))

    def send(self, data: bytes) -> None:
        """Queue one frame for its peers (decided now: the routing of this moment); it goes out
        with the rest of the burst at `flush`."""
        if self.scheme == "udpin":
            # Several ground stations: routed as ArduPilot does (sitl_plant/routing.py).
            dests = tuple(self._peers.destinations(data, time.monotonic()))
        elif self.scheme == "udpout":
            dests = () if self._peer is None else (self._peer,)
        else:
            dests = ()  # tcpin: the one client at flush
        queued = self._queued
        if (
            queued
            and queued[-1][0] == dests
            and len(queued[-1][1]) + len(data)
            <= (DATAGRAM_MAX_BYTES if self.scheme != "tcpin" else 1 << 16)
        ):
            queued[-1][1].extend(data)
        else:
            queued.append((dests, bytearray(data)))

    def flush(self) -> None:
        """Write the queued frames: consecutive frames for the same peers share a datagram
        (whole frames, at most DATAGRAM_MAX_BYTES); a full socket buffer or a vanished peer
        drops that datagram only, like a radio would."""
        queued, self._queued = self._queued, []
        for dests, data in queued:
            try:
                if self.scheme == "tcpin":
                    if self._client is not None:
                        self._client.sendall(data)
                else:
                    for addr in dests:
                        self._sendto(data, addr)
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._close_client()

    def _sendto(self, data: bytes | bytearray, addr: tuple[str, int]) -> None:
        """One datagram to one peer; a full buffer or a vanished peer drops only this one."""
        with contextlib.suppress(BlockingIOError, InterruptedError, OSError):
            self.sock.sendto(data, addr)

    def close(self) -> None:
        self._close_client()
        with contextlib.suppress(Exception):
            self.sel.unregister(self.sock)
        self.sock.close()
        self.sel.close()


class _Collector:
    """File-like sink for pymavlink's `MAVLink.send`."""

    def __init__(self) -> None:
        self.packets: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.packets.append(bytes(data))


@dataclass
class EndpointStats:
    """Counters for diagnostics and tests."""

    received_messages: int = 0
    bad_packets: int = 0
    handler_errors: int = 0
    sent_packets: int = 0
    lockstep_steps: int = 0
    realtime_rebases: int = 0  # real time: stalls longer than REALTIME_REBASE_S (clock held)
    realtime_max_behind_ns: int = 0  # real time: the largest backlog seen (vehicle ns)
    refused_frames: int = 0  # signing on: unsigned / wrongly signed / replayed, dropped


def build_truth(config: EmulatorConfig) -> tuple[PlantParams, float, float]:
    """Truth-model parameters with the configured perturbation (mass %, inertia %)."""
    overrides = dict(config.params)
    mass_pct = overrides.get("SIM_MASS_PCT", config.perturb_mass_pct)
    inertia_pct = overrides.get("SIM_INERTIA_PCT", config.perturb_inertia_pct)
    try:
        nominal = load_plant_params(config.vehicle)
    except (OSError, ValueError) as exc:
        raise EmulatorError(str(exc)) from None
    truth = nominal.perturbed(1.0 + mass_pct / 100.0, 1.0 + inertia_pct / 100.0)
    return truth, mass_pct, inertia_pct


class Emulator:
    """The built-in vehicle: `start()` (background thread), `run()` (blocking), `stop()`."""

    def __init__(self, config: EmulatorConfig, signing_key: SigningKey | None = None) -> None:
        """`signing_key`: in-process callers pass the key itself; otherwise it is read from
        `config.signing_key_file` (if any)."""
        self.config = config
        self.signing = _link_signing(config, signing_key)
        self._signed_peer = False  # udpin: the peer was adopted on a verified frame
        self._verified_seen = 0  # self.signing.verified when the last frame was handled
        self._chunk_sender: tuple[str, int] | None = None  # udpin: who sent the chunk at hand
        self._chunk_data = b""  # the datagram at hand (the routing table learns its sysids)
        overrides = dict(config.params)
        self.truth, mass_pct, inertia_pct = build_truth(config)
        noise_on = bool(overrides.get("SIM_NOISE", 1.0 if config.noise else 0.0))
        wind = np.array(config.wind_ned_m_s, dtype=float)
        wind[0] = overrides.get("SIM_WIND_N", wind[0])
        wind[1] = overrides.get("SIM_WIND_E", wind[1])
        wind[2] = overrides.get("SIM_WIND_D", wind[2])
        wind_cfg = None
        if np.any(wind != 0.0) or config.wind_turbulence_m_s > 0.0:
            try:
                wind_cfg = WindConfig(
                    mean_ned_m_s=wind, turbulence_std_m_s=np.full(3, config.wind_turbulence_m_s)
                )
            except ValueError as exc:
                raise EmulatorError(f"wind: {exc}") from None
        dt_ns = max(1, round(1e9 / config.physics_rate_hz))
        start_ns = round(config.uptime_s() * 1e9 / dt_ns) * dt_ns  # on the physics grid
        try:
            self.sim = Simulator(
                self.truth,
                model="paper" if config.model == "paper" else "full",
                physics_rate_hz=config.physics_rate_hz,
                wind=wind_cfg,
                noise=DEFAULT_NOISE if noise_on else None,
                seed=config.seed,
                start_ns=start_ns,
            )
        except ValueError as exc:
            raise EmulatorError(str(exc)) from None
        estimator = Estimator(
            EstimatorConfig(config.warmup_s(), config.gps, config.estimator_error, config.seed),
            start_ns,
            GPS_FIELD_LLA,
        )
        cls = PERSONALITIES[config.autopilot]
        startup = _startup_params(config, self.truth, (mass_pct, inertia_pct), wind, noise_on)
        startup["SIM_UPTIME"] = start_ns * 1e-9
        startup.update(overrides)
        self._startup_params = startup
        try:
            self.personality: Personality = cls(
                self.sim,
                self.truth,
                sysid=config.sysid,
                compid=config.compid,
                param_overrides=startup,
                emulator_params=emulator_param_specs(),
                estimator=estimator,
            )
        except ValueError as exc:
            raise EmulatorError(str(exc)) from None
        # Cut windows are given in vehicle seconds after the emulator's start.
        self.uplink: ImpairedLink[Any] = ImpairedLink(
            _shift_cuts(config.uplink, start_ns), config.seed * 2 + 1
        )
        self.downlink: ImpairedLink[bytes] = ImpairedLink(
            _shift_cuts(config.downlink, start_ns), config.seed * 2 + 2
        )
        self.personality.param_listeners.append(self._param_changed)
        self.t_ns = self.sim.t_ns
        self.stats = EndpointStats()
        self._collector = _Collector()
        self._out = mavlink.MAVLink(
            self._collector, srcSystem=config.sysid, srcComponent=config.compid
        )
        self._packer = FramePacker(self._out)  # frames with `_out`'s sequence numbers
        self._in = mavlink.MAVLink(None, srcSystem=config.sysid, srcComponent=config.compid)
        self._in.robust_parsing = True
        self._gcs_packer = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.outgoing: list[Any] | None = None  # set to [] to record every sent message
        self._transport: _Transport | None = None
        self._thread: threading.Thread | None = None
        self._process: Any = None  # multiprocessing.Process when serving in a child
        self._stop: Any = threading.Event()  # a multiprocessing.Event in a child process
        self._stop_reason: str | None = None  # set by request_stop (signal handlers)
        self._watch_fd: int | None = None  # write end of the child's watch pipe
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._log: TruthLog | None = None  # opened by run(), in the serving process
        self.personality.on_time(self.t_ns)

    # ---------------------------------------------------------------- lifecycle
    @property
    def listen_url(self) -> str:
        """The bound URL (with the real port when the config asked for port 0)."""
        return self._transport.url if self._transport is not None else self.config.listen

    def bind(self) -> str:
        if self._transport is None:
            self._transport = _Transport(self.config.listen)
        return self._transport.url

    def ready_line(self) -> str:
        clock = "lockstep" if self.config.lockstep else f"real time x{self.config.speed:g}"
        key = self.signing.key_fingerprint
        signing = "" if key is None else f", signing key {key}"  # a fingerprint, not the key
        return (
            f"sitl-plant: listening on {self.listen_url} ({self.config.autopilot}, {clock}"
            f"{signing})"
        )

    def start(self) -> str:
        """Bind, then serve in a daemon thread; returns the bound URL."""
        url = self.bind()
        self._thread = threading.Thread(target=self._serve, name="sitl-plant", daemon=True)
        self._thread.start()
        return url

    def start_process(self) -> str:
        """Bind, then serve in a forked child process; returns the bound URL.

        The child has its own interpreter lock, so a GCS in this process does not contend
        with the physics for it (`gcs fly` with the embedded emulator). The parent's `sim`,
        `personality` and `stats` stay frozen at the fork: use `start()` when the caller needs
        the truth state. Linux/macOS only (fork); falls back to `start()`.

        The child dies with this process (sitl_plant/lifecycle.py: the kernel's parent-death
        signal where there is one, and a watch pipe), however this process ends: SIGKILL,
        SIGTERM, SIGHUP or Ctrl-C. It ignores SIGINT and SIGHUP itself (a terminal sends them to
        the whole process group; the GCS decides how a flight ends and its vehicle keeps
        flying meanwhile) and treats SIGTERM as `stop()`: its log is finished either way.
        """
        url = self.bind()
        try:
            ctx = multiprocessing.get_context("fork")
        except ValueError:  # pragma: no cover - no fork on this platform
            return self.start()
        self._stop = ctx.Event()
        watch_r, watch_w = os.pipe()
        parent_pid = os.getpid()
        self._process = ctx.Process(
            target=self._serve_child, args=(parent_pid, watch_r, watch_w), name="sitl-plant",
            daemon=True,
        )  # fmt: skip
        try:
            self._process.start()
        finally:
            os.close(watch_r)
        self._watch_fd = watch_w
        return url

    @property
    def pid(self) -> int | None:
        """The serving child's process id (None unless started with `start_process`)."""
        return None if self._process is None else int(self._process.pid)

    def request_stop(self, reason: str = "") -> None:
        """Ask the serving loop to end at its next poll (at most 50 ms wall), which finishes
        the log. Safe from a signal handler or any thread (it only sets an attribute)."""
        self._stop_reason = reason or "stop requested"

    def _stopping(self) -> bool:
        return self._stop_reason is not None or self._stop.is_set()

    def _serve_child(self, parent_pid: int, watch_r: int, watch_w: int) -> None:
        os.close(watch_w)  # only the parent may hold the write end (its exit closes it)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, lambda signum, frame: self.request_stop("SIGTERM"))
        die_with_parent(parent_pid, watch_r, self.request_stop)
        self._serve()
        if self._error is not None:  # pragma: no cover - reported by the exit code
            raise SystemExit(1)

    def _serve(self) -> None:
        try:
            self.run()
        except BaseException as exc:  # surfaced by stop()
            self._error = exc

    def run(self) -> None:
        """Serve until `stop()` (blocking)."""
        self.bind()
        if self.config.log_path is not None:
            self._open_log(self.config.log_path)
        self._ready.set()
        try:
            if self.config.lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()
        finally:
            if self._log is not None:
                log, self._log = self._log, None
                log.close()

    def _open_log(self, path: str) -> None:
        from sitl_plant.truth_log import TruthLog, emulator_metadata

        try:
            self._log = TruthLog(path, truth_rate_hz=self.config.log_rate_hz)
        except OSError as exc:
            raise EmulatorError(f"log {path!r}: {exc.strerror or exc}") from None
        noise = DEFAULT_NOISE if self._startup_params["SIM_NOISE"] else None
        for name, data in emulator_metadata(self.config, self._startup_params, noise).items():
            self._log.metadata(name, data)
        self._log_truth()
        self._log.flush()

    def _log_truth(self) -> None:
        assert self._log is not None
        p = self.personality
        self._log.truth(self.sim.t_ns, self.sim.truth, self.sim.wind_ned_m_s,
                        landed=self.sim.landed, armed=p.armed, mode=p.mode_name(),
                        custom_mode=p.custom_mode())  # fmt: skip

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)
        if self._process is not None:
            proc, self._process = self._process, None
            proc.join(timeout_s)
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout_s)
            if proc.exitcode not in (0, None):
                self._error = RuntimeError(f"emulator process exited with {proc.exitcode}")
        if self._watch_fd is not None:
            fd, self._watch_fd = self._watch_fd, None
            os.close(fd)
        if self._transport is not None:
            self._transport.close()
            self._transport = None
        if self._error is not None:
            err, self._error = self._error, None
            raise RuntimeError(f"emulator loop failed: {err!r}") from err

    def __enter__(self) -> Emulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---------------------------------------------------------------- loops
    def _run_lockstep(self) -> None:
        assert self._transport is not None
        last_activity = time.monotonic()
        while not self._stopping():
            accepted = self._receive_all(self._transport.poll(0.05))
            self._transport.flush()  # the answer to what was read: one burst
            if self._log is not None:
                self._log.maybe_flush(self.stats.lockstep_steps)
            now = time.monotonic()
            if accepted:  # refused frames (signing) are not a live client
                last_activity = now
            elif now - last_activity >= 1.0:
                # Idle: vehicle time stands still, so keep the link alive on the wall clock
                # (and repeat a mission upload's request, whose retry is on vehicle time).
                last_activity = now
                self.personality.send(self.personality.msg_heartbeat())
                self.personality.on_lockstep_idle()
                self._flush()
                self._transport.flush()

    def _run_realtime(self) -> None:
        """Free running: the vehicle clock follows the wall clock (times `speed`).

        After a stall (the host starved this process) the backlog is caught up one control
        period at a time, reading the link in between, so a setpoint that arrived during the
        stall acts at the next period instead of after the whole backlog; the vehicle clock
        keeps to the wall clock, as a real vehicle's does (a client's TIMESYNC mapping stays
        right). Only a stall longer than REALTIME_REBASE_S (a debugger, a suspended laptop)
        moves the clock: it resumes from where it stopped, says so in a STATUSTEXT and on
        stderr, and `stats.realtime_rebases` counts it."""
        assert self._transport is not None
        clock = RealtimeClock(self.config.speed, self.t_ns)
        while not self._stopping():
            target = clock.target_ns()
            behind_ns = target - self.t_ns
            self.stats.realtime_max_behind_ns = max(self.stats.realtime_max_behind_ns, behind_ns)
            if behind_ns > REALTIME_REBASE_S * 1e9:
                self._rebase(clock, behind_ns)
                target = self.t_ns
            while self.t_ns < target and not self._stopping():
                self._advance_to(min(target, self.t_ns + CATCH_UP_SLICE_NS))
                self._flush()
                self._transport.flush()
                if self.t_ns < target:
                    self._receive_all(self._transport.poll(0.0))
            self._flush()
            self._transport.flush()
            nxt = self._next_event_ns()
            wait_s = (clock.wall_ns_for(nxt) - time.monotonic_ns()) * 1e-9
            self._receive_all(self._transport.poll(min(max(wait_s, 0.0), 0.02)))
            self._transport.flush()
            if self._log is not None:
                self._log.maybe_flush()

    def _rebase(self, clock: RealtimeClock, behind_ns: int) -> None:
        self.stats.realtime_rebases += 1
        clock.rebase(self.t_ns)
        text = f"emulator {behind_ns / 1e9:.1f} s behind real time: clock held"
        self.personality.statustext(mavlink.MAV_SEVERITY_WARNING, text)
        print(text, file=sys.stderr, flush=True)

    def _next_event_ns(self) -> int:
        nxt = self.personality.next_event_ns()
        for link in (self.uplink, self.downlink):
            due = link.next_due_ns()
            if due is not None and due < nxt:
                nxt = due
        return nxt

    # ---------------------------------------------------------------- time
    def _advance_to(self, target_ns: int) -> None:
        """Integrate to `target_ns`, stopping at every control tick, telemetry and delivery."""
        while self.t_ns < target_ns:
            nxt = max(min(target_ns, self._next_event_ns()), self.t_ns + 1)
            self.sim.advance(nxt - self.t_ns)
            self.t_ns = nxt
            self._deliver_uplink()
            self.personality.on_time(self.t_ns)
            if self._log is not None and self._log.truth_due(self.sim.t_ns):
                self._log_truth()
            self._flush()

    def step(self) -> None:
        """Advance one lockstep period (for in-process use without a socket tick)."""
        self._advance_to(self.t_ns + self.config.lockstep_period_ns)
        self._flush()
        if self._transport is not None:
            self._transport.flush()

    def inject(self, msg: Any) -> None:
        """In-process use: handle `msg` as if the GCS (sysid 255) had sent it on the link
        (unsigned: with a signing key set, only what the autopilot accepts unsigned acts)."""
        self._receive_chunk(msg.pack(self._gcs_packer))
        self._gcs_packer.seq = (self._gcs_packer.seq + 1) % 256
        if self._transport is not None:
            self._transport.flush()

    # ---------------------------------------------------------------- receive path
    def _receive_all(self, chunks: list[tuple[bytes, tuple[str, int] | None]]) -> int:
        """Handle received chunks (with their udpin senders); returns the accepted count."""
        accepted = 0
        assert self._transport is not None
        for chunk, addr in chunks:
            if not self.signing.active:
                self._transport.adopt(addr, chunk)  # every sender is a peer
            self._chunk_sender = addr
            self._chunk_data = chunk
            accepted += self._receive_chunk(chunk)
        self._chunk_sender = None
        self._chunk_data = b""
        return accepted

    def _adopt_sender(self) -> None:
        """Signing on, a frame accepted: its udpin sender becomes the peer (the downlink's
        address) if the frame's signature verified, or, until there is such a peer, whatever
        was accepted (an allow-listed HEARTBEAT: a GCS with a wrong key then hears the signed
        heartbeats and can say so). An unsigned sender cannot take a signed peer's place."""
        verified = self.signing.verified > self._verified_seen
        self._verified_seen = self.signing.verified
        if self._chunk_sender is None or self._transport is None:
            return
        if verified or not self._signed_peer:
            self._signed_peer = self._signed_peer or verified
            self._transport.adopt(self._chunk_sender, self._chunk_data)

    def _receive_chunk(self, chunk: bytes) -> int:
        """Parse and handle one chunk; returns how many messages were accepted."""
        try:
            msgs = self._in.parse_buffer(chunk) or []
        except Exception:
            self.stats.bad_packets += 1
            msgs = []
            self._reset_parser()
        before = self.stats.received_messages
        for msg in msgs:
            try:
                self._receive(msg)
            except Exception:
                self.stats.handler_errors += 1
        self._flush()
        return self.stats.received_messages - before

    def _reset_parser(self) -> None:
        self._in = mavlink.MAVLink(
            None, srcSystem=self.config.sysid, srcComponent=self.config.compid
        )
        self._in.robust_parsing = True

    def _receive(self, msg: Any) -> None:
        """One parsed message: dropped if bad or refused by signing, else logged and handed
        to the personality (through the uplink impairment); `received_messages` counts it."""
        name = msg.get_type()
        if name == "BAD_DATA" or name.startswith("UNKNOWN"):
            self.stats.bad_packets += 1
            return
        if self.signing.active:
            if not self.signing.accept(bytes(msg.get_msgbuf())):
                self.stats.refused_frames += 1
                return
            self._adopt_sender()
        self.stats.received_messages += 1
        if name == "SETUP_SIGNING":  # never logged, never queued: its payload is the key
            self._setup_signing(msg)
            return
        if self._log is not None:
            self._log.frame("in", self.t_ns, msg.get_msgbuf())
        if self.config.lockstep and name == "HEARTBEAT":
            # Vehicle time may stand still: answer a GCS heartbeat so clients can connect.
            self.personality.send(self.personality.msg_heartbeat())
        self.uplink.submit(msg, self.t_ns, len(msg.get_msgbuf()))
        self._deliver_uplink()
        self._drain_outbox()
        if self.config.lockstep and name in LOCKSTEP_TICKS:
            self.stats.lockstep_steps += 1
            self._advance_to(self.t_ns + self.config.lockstep_period_ns)

    def _setup_signing(self, msg: Any) -> None:
        """SETUP_SIGNING (it got through the signature check): as the autopilot handles it;
        no answer on the link (neither autopilot sends one), one line on stderr."""
        if msg.target_system not in (0, self.config.sysid):
            return
        what = self.signing.handle_setup_signing(msg)
        fingerprint = self.signing.key_fingerprint
        shown = f" (key {fingerprint})" if fingerprint is not None and what == "key set" else ""
        print(f"sitl-plant: SETUP_SIGNING: {what}{shown}", file=sys.stderr, flush=True)

    def _deliver_uplink(self) -> None:
        for msg in self.uplink.pop_due(self.t_ns):
            try:
                self.personality.handle(msg, self.t_ns)
            except Exception:
                self.stats.handler_errors += 1

    # ---------------------------------------------------------------- send path
    def _drain_outbox(self) -> None:
        outbox = self.personality.outbox
        if not outbox:
            return
        pack = self._packer.pack  # pymavlink's bytes, framed faster (sitl_plant/wire_pack.py)
        signing = self.signing.active
        lockstep = self.config.lockstep
        for msg in outbox:
            packet = pack(msg)
            # lockstep: the end-of-tick marker jumps the radio's queue, its bytes charged
            # (sitl_plant/link_impairment.py)
            marker = lockstep and msg.id == MSG_ID_SYSTEM_TIME
            if signing:
                packet = self.signing.sign(packet, _crc_extra(packet))
            self.downlink.submit(packet, self.t_ns, len(packet), express=marker)
        if self.outgoing is not None:
            self.outgoing.extend(outbox)
        outbox.clear()

    def _flush(self) -> None:
        self._drain_outbox()
        due = self.downlink.pop_due(self.t_ns)
        if self._transport is None:
            return  # in-process use without a socket: `outgoing` records what was sent
        log = self._log
        for packet in due:
            self._transport.send(packet)
            self.stats.sent_packets += 1
            if log is not None:
                log.frame("out", self.t_ns, packet)

    # ---------------------------------------------------------------- parameters
    def _param_changed(self, name: str, value: float) -> None:
        up, dn = self.uplink.config, self.downlink.config
        if name == "SIM_LOSS_UP":
            self.uplink.config = _replace(up, loss=value)
        elif name == "SIM_LOSS_DN":
            self.downlink.config = _replace(dn, loss=value)
        elif name in ("SIM_DELAY_MS", "SIM_JITTER_MS", "SIM_DUP", "SIM_CUT"):
            key = {
                "SIM_DELAY_MS": "delay_ns",
                "SIM_JITTER_MS": "jitter_ns",
                "SIM_DUP": "duplicate",
                "SIM_CUT": "cut",
            }[name]
            conv: Any = (
                int(value * 1e6)
                if key.endswith("_ns")
                else (bool(value) if key == "cut" else value)
            )
            self.uplink.config = _replace(up, **{key: conv})
            self.downlink.config = _replace(dn, **{key: conv})


def _startup_params(
    config: EmulatorConfig,
    truth: PlantParams,
    perturbation_pct: tuple[float, float],
    wind: Any,
    noise_on: bool,
) -> dict[str, float]:
    """The SIM_ parameters' start-up values from the configuration (read back by clients)."""
    return {
        "SIM_MASS_PCT": perturbation_pct[0],
        "SIM_INERTIA_PCT": perturbation_pct[1],
        "SIM_WIND_N": float(wind[0]),
        "SIM_WIND_E": float(wind[1]),
        "SIM_WIND_D": float(wind[2]),
        "SIM_NOISE": 1.0 if noise_on else 0.0,
        "SIM_SEED": float(config.seed),
        "SIM_MAX_THRUST": truth.max_collective_thrust_n,
        "SIM_MAX_TRQ_X": float(truth.max_torque_frd_nm[0]),
        "SIM_MAX_TRQ_Y": float(truth.max_torque_frd_nm[1]),
        "SIM_MAX_TRQ_Z": float(truth.max_torque_frd_nm[2]),
        "SIM_LOSS_UP": config.uplink.loss,
        "SIM_LOSS_DN": config.downlink.loss,
        "SIM_DELAY_MS": config.uplink.delay_ns / 1e6,
        "SIM_JITTER_MS": config.uplink.jitter_ns / 1e6,
        "SIM_DUP": config.uplink.duplicate,
        "SIM_CUT": 1.0 if config.uplink.cut else 0.0,
        "SIM_HOVER_TRUE": 1.0 if config.hover_param == "true" else 0.0,
        "SIM_BAT_SAG": config.battery_sag_pct_per_min,
        "SIM_EKF_WARMUP": config.warmup_s(),
        "SIM_MOT_ARM_DLY": config.motor_arming_delay_s(),
        "SIM_GPS": 1.0 if config.gps else 0.0,
        "SIM_EST_ERR": 1.0 if config.estimator_error else 0.0,
    }


def _link_signing(config: EmulatorConfig, key: SigningKey | None) -> EmulatorSigning:
    """The link's signing state: `key`, else the configured key file, else none (yet)."""
    if key is None and config.signing_key_file is not None:
        from flightdefs.mavlink_signing import SigningKeyError, load_key_file

        try:
            key = load_key_file(config.signing_key_file)
        except SigningKeyError as exc:
            raise EmulatorError(f"--signing-key {exc}") from None
    secure = config.listen.startswith("tcpin:")  # ArduPilot SITL's SERIAL0 (channel 0)
    return EmulatorSigning(config.autopilot, key, secure_link=secure)


def _crc_extra(packet: bytes) -> int:
    """CRC_EXTRA of a packed MAVLink 2 frame's message (the emulator sends only known ones)."""
    return int(mavlink.mavlink_map[int.from_bytes(packet[7:10], "little")].crc_extra)


def _replace(cfg: ImpairmentConfig, **changes: Any) -> ImpairmentConfig:
    return replace(cfg, **changes)


def _shift_cuts(cfg: ImpairmentConfig, start_ns: int) -> ImpairmentConfig:
    """Cut windows relative to the emulator's start, on the vehicle clock."""
    if not cfg.cuts_ns or start_ns == 0:
        return cfg
    return replace(cfg, cuts_ns=tuple((a + start_ns, b + start_ns) for a, b in cfg.cuts_ns))


def main_loop(config: EmulatorConfig) -> int:
    """Run an emulator in the foreground, print the ready line, serve until stopped.

    SIGTERM, SIGINT (even when a shell started us with it ignored, as in `sitl-plant &`) and
    SIGHUP (unless ignored: nohup) stop it cleanly: the loop ends and `--log` is finished with
    its MCAP summary and index. Exit status 0."""
    emulator = Emulator(config)
    emulator.bind()
    print(emulator.ready_line(), flush=True)
    with StopSignals(emulator.request_stop) as signals:
        try:
            emulator.run()
        except KeyboardInterrupt:
            pass
        finally:
            emulator.stop()
    if signals.received is not None:
        log = f"; log {config.log_path} closed" if config.log_path is not None else ""
        print(f"sitl-plant: stopped by {signals.received}{log}", file=sys.stderr)
    refused = emulator.signing.rejected
    if refused:
        reasons = ", ".join(f"{n} {why}" for why, n in refused.most_common())
        print(f"sitl-plant: signing refused {sum(refused.values())} frames ({reasons})",
              file=sys.stderr)  # fmt: skip
    if not (config.uplink.is_transparent and config.downlink.is_transparent):
        print(f"sitl-plant: link {link_report(emulator)}", file=sys.stderr)
    sys.stdout.flush()
    return 0


def link_report(emulator: Emulator) -> str:
    """What the impairment did, per direction: `uplink lost L of S (B in bursts), ...` (the
    fault-matrix tests read it to check the loss they asked for was the loss applied)."""
    parts = []
    for name, link in (("uplink", emulator.uplink), ("downlink", emulator.downlink)):
        st = link.stats
        parts.append(f"{name} lost {st.lost} of {st.submitted} ({st.burst_lost} in bursts)")
    return ", ".join(parts)
