"""Fly a mission offboard over MAVLink: the sliding-mode corrected attitude/thrust setpoints
streamed to the built-in emulator, a PX4 or ArduPilot SITL, or a real vehicle.

examples:
  gcs fly                                   # paper mission, smc2, built-in emulator (real time)
  gcs fly --lockstep --json                 # the same, as fast as the CPU allows, JSON summary
  gcs fly missions/figure8.toml --law se3 --perturb 20 --noise --delay-ms 10
  gcs fly --connect udpin:0.0.0.0:14540 --autopilot px4          # PX4 SITL (SIH)
  gcs fly --connect tcp:127.0.0.1:5760 --autopilot ardupilot --yes  # ArduCopter SITL
  gcs fly --connect /dev/ttyUSB0,57600 --autopilot px4          # a serial radio (link budget)

exit codes: 0 flight completed; 1 flight aborted (vehicle handed to HOLD/LAND or to the pilot);
2 bad input or refused by the preflight; 3 link failure (unreachable, no heartbeat) or the
vehicle not ready (no position estimate within --preflight-timeout); 4 the vehicle refused
(arming, takeoff, offboard mode); 130 interrupted before flying.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:
    from gcs.flight import FlightConfig, FlightResult
    from gcs.flightlog import FlightLogWriter
    from gcs.laws.base import ControlLaw
    from gcs.link.transport import Clock
    from gcs.mission import Mission

DEFAULT_RUNS_DIR = Path("runs")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("mission", nargs="?", type=Path, help="mission TOML (default: paper)")
    p.add_argument(
        "--connect",
        metavar="URL",
        help="udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT "
        "or a serial device[,baud] (/dev/ttyUSB0,57600); default: start the built-in emulator",
    )
    p.add_argument(
        "--autopilot",
        choices=("auto", "px4", "ardupilot"),
        default="auto",
        help="autopilot (auto: from the HEARTBEAT; embedded emulator: px4)",
    )
    p.add_argument("--law", choices=("smc2", "smc4", "pid", "se3", "ff"), default="smc2")
    p.add_argument("--gains", type=Path, metavar="FILE", help="gains TOML overlay")
    p.add_argument(
        "--rate",
        type=float,
        default=100.0,
        metavar="HZ",
        help="control/setpoint rate (default 100; 250 works)",
    )
    p.add_argument(
        "--pace",
        choices=("deadline", "telemetry"),
        default="deadline",  # gcs.flight.config.DEFAULT_PACE (not imported: a light --help)
        help="what wakes the real-time loop: an absolute deadline per period, or each complete "
        "new state (the deadline then watches for missing telemetry); default deadline: it "
        "tracked as well or better under --delay-ms 10 (docs/theory.md). Lockstep is paced by the "
        "vehicle's ticks either way; --backend mavsdk is deadline-paced",
    )
    p.add_argument("--log", type=Path, metavar="FILE.mcap", help="log file (default runs/)")
    p.add_argument("--backend", choices=("pymavlink", "mavsdk"), default="pymavlink")
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="lockstep with the emulator: vehicle time advances per setpoint",
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--yes",
        action="store_true",
        help="allow gcs to set the parameters it needs: ArduPilot GUID_OPTIONS bit 3 (thrust, "
        "not climb rate) and ATC_ANGLE_BOOST 0",
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="give up (exit 3) when no vehicle answers within S seconds (default 10; > 0)",
    )
    _add_preflight(p)
    p.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing key file "
        "(mode 0600; 64 hex digits or a passphrase): sign all, accept only signed",
    )
    _add_limits(p)
    _add_emulator(p)


def _add_preflight(p: argparse.ArgumentParser) -> None:
    """The wait for the vehicle, the EKF origin without GPS, the link's capacity."""
    p.add_argument(
        "--preflight-timeout",
        type=float,
        default=300.0,
        metavar="S",
        help="wait up to S seconds for the vehicle's position estimate (default 300: a GPS "
        "cold start; ArduCopter SITL needs ~40 s), then exit 3 naming what is missing",
    )
    p.add_argument(
        "--ekf-origin",
        metavar="LAT,LON,ALT",
        help="a vehicle without GPS (motion capture): send SET_GPS_GLOBAL_ORIGIN (degrees, "
        "degrees, m AMSL) until the vehicle confirms it",
    )
    p.add_argument(
        "--baud",
        type=int,
        metavar="N",
        help="the link is a serial radio of N baud (N/10 bytes/s each way): fit the telemetry "
        "and setpoint rates to it (default: the baud of a serial --connect, else unlimited)",
    )


def _add_limits(p: argparse.ArgumentParser) -> None:
    """Abort bounds, the geofence and the autopilot-specific overrides."""
    p.add_argument(
        "--max-error",
        type=float,
        default=1.0,
        metavar="M",
        help="abort when the position error exceeds this (default 1 m)",
    )
    p.add_argument(
        "--stale-after",
        type=float,
        default=0.5,
        metavar="S",
        help="abort when the newest state is older than this (default 0.5 s)",
    )
    p.add_argument(
        "--max-delay",
        type=float,
        default=0.3,  # gcs.flight.config.MAX_LOOP_DELAY_S (not imported: a light --help)
        metavar="S",
        help="hand the vehicle to HOLD when the link's round trip (TIMESYNC) stays above this "
        "for 0.5 s (default 0.3 s)",
    )
    p.add_argument(
        "--fence-radius",
        type=float,
        metavar="M",
        help="geofence radius around home (default: mission extent + 3 m)",
    )
    p.add_argument(
        "--fence-height",
        type=float,
        metavar="M",
        help="geofence ceiling above home (default: mission top + 3 m)",
    )
    p.add_argument(
        "--allow-torque-control",
        action="store_true",
        help="let smc4 send SET_ACTUATOR_CONTROL_TARGET to a non-emulator vehicle",
    )
    p.add_argument(
        "--invert-thr-mdl-fac",
        action="store_true",
        help="PX4: invert THR_MDL_FAC in the GCS; only for a setup whose thrust command is "
        "not linearised downstream (PX4's own mixer already does it; see docs)",
    )
    p.add_argument(
        "--hover-thrust",
        type=float,
        metavar="T",
        help="hover thrust command in (0, 1), used only when the autopilot's MPC_THR_HOVER / "
        "MOT_THST_HOVER cannot be read (otherwise the preflight refuses to fly)",
    )
    p.add_argument("--no-status", action="store_true", help="no live status line")


def _add_emulator(p: argparse.ArgumentParser) -> None:
    """Options of the built-in emulator (without --connect)."""
    emu = p.add_argument_group("built-in emulator (without --connect)")
    emu.add_argument(
        "--perturb",
        type=float,
        default=0.0,
        metavar="PCT",
        help="true mass and inertia off by PCT percent",
    )
    emu.add_argument("--noise", action="store_true", help="sensor noise on")
    emu.add_argument(
        "--delay-ms", type=float, default=0.0, metavar="D", help="added link delay each way"
    )
    hover = emu.add_mutually_exclusive_group()
    hover.add_argument(
        "--hover-nominal",
        action="store_true",
        help="the hover parameter is the nominal vehicle's (the default, as on a real vehicle: "
        "a --perturb is hidden from the thrust map until the hover estimate finds it)",
    )
    hover.add_argument(
        "--hover-true",
        action="store_true",
        help="the hover parameter is the perturbed truth's (a long-learnt ArduCopter)",
    )
    emu.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="start-up value of an emulator parameter (autopilot or SIM_*, repeatable)",
    )
    emu.add_argument(
        "--no-hover-estimate",
        action="store_true",
        help="keep the thrust map on the hover parameter (no online hover estimate)",
    )


def run(args: argparse.Namespace) -> int:
    from gcs.errors import UserError

    state: dict[str, Any] = {"log": None}
    try:
        return _run(args, state)
    except UserError as exc:
        # --json: a machine reads stdout, so a refusal or a link failure is one JSON object
        # too (the one-line error still goes to stderr, printed by gcs.cli)
        if args.json:
            log = state["log"]
            out = {"completed": False, "exit_code": exc.exit_code, "error": str(exc),
                   "log": str(log) if log is not None else None}  # fmt: skip
            print(json.dumps(out))
        raise


def validate_options(args: argparse.Namespace) -> None:
    """Numbers and the URL, before anything is opened or written (UserError, exit 2)."""
    import math

    from gcs.errors import UserError
    from gcs.link.url import parse_connect_url

    if not args.rate > 0 or args.rate > 1000:
        raise UserError(f"--rate {args.rate}: must be in (0, 1000] Hz")
    positive = {"--connect-timeout": args.connect_timeout, "--max-error": args.max_error,
                "--stale-after": args.stale_after, "--fence-radius": args.fence_radius,
                "--max-delay": args.max_delay,
                "--fence-height": args.fence_height}  # fmt: skip
    for name, value in positive.items():
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UserError(f"{name} {value:g}: must be a positive number")
    for name, value in (("--perturb", args.perturb), ("--delay-ms", args.delay_ms)):
        if not math.isfinite(value):
            raise UserError(f"{name} {value:g}: not finite")
    if not args.perturb > -90.0:
        raise UserError(f"--perturb {args.perturb:g}: must be > -90 (%)")
    if args.delay_ms < 0.0:
        raise UserError(f"--delay-ms {args.delay_ms:g}: must be >= 0")
    if args.hover_thrust is not None and not 0.0 < args.hover_thrust < 1.0:
        raise UserError(f"--hover-thrust {args.hover_thrust:g}: must be in (0, 1)")
    t = args.preflight_timeout
    if not (math.isfinite(t) and t > 0):
        raise UserError(f"--preflight-timeout {t:g}: must be a positive number")
    if args.baud is not None and args.baud <= 0:
        raise UserError(f"--baud {args.baud}: must be a positive integer")
    ekf_origin(args)
    emulator_params(args)
    if args.connect is not None:
        parse_connect_url(args.connect)
    if args.lockstep and args.connect and args.backend == "mavsdk":
        raise UserError("--lockstep needs the pymavlink backend (MAVSDK re-sends on its own)")
    if args.signing_key is not None:  # checked before anything is written (exit 2)
        _signing(args, args.backend != "mavsdk", "--signing-key needs the pymavlink backend")


def ekf_origin(args: argparse.Namespace) -> tuple[float, float, float] | None:
    """--ekf-origin LAT,LON,ALT as numbers (UserError naming the value)."""
    import math

    from gcs.errors import UserError

    if args.ekf_origin is None:
        return None
    parts = str(args.ekf_origin).split(",")
    try:
        lat, lon, alt = (float(x) for x in parts)
    except ValueError:
        raise UserError(f"--ekf-origin {args.ekf_origin!r}: expected LAT,LON,ALT") from None
    if not (all(map(math.isfinite, (lat, lon, alt))) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise UserError(f"--ekf-origin {args.ekf_origin!r}: latitude/longitude out of range")
    return lat, lon, alt


def emulator_params(args: argparse.Namespace) -> tuple[tuple[str, float], ...]:
    """--param NAME=VALUE ... as (name, value) pairs (UserError naming the bad one)."""
    from gcs.errors import UserError

    out = []
    for item in args.param:
        name, sep, value = str(item).partition("=")
        try:
            number = float(value)
        except ValueError:
            number = float("nan")
        if not sep or not name.strip() or number != number:
            raise UserError(f"--param {item!r}: expected NAME=VALUE with a number")
        out.append((name.strip(), number))
    return tuple(out)


def link_capacity_bytes_s(args: argparse.Namespace) -> float | None:
    """--baud, else a serial --connect's baud: N / 10 bytes/s (8 data bits, start, stop)."""
    from gcs.link.url import parse_connect_url

    if args.baud is not None:
        return float(args.baud) / 10.0
    if args.connect is not None:
        url = parse_connect_url(args.connect)
        if url.scheme == "serial":
            return url.baud / 10.0
    return None


def _run(args: argparse.Namespace, state: dict[str, Any]) -> int:
    from gcs.errors import UserError
    from gcs.flight import EXIT_LINK, EXIT_REFUSED
    from gcs.flightlog import FlightLogWriter, toml_metadata
    from gcs.link.transport import LockstepClock, SystemClock
    from gcs.mission import DEFAULT_MISSION, load_mission

    validate_options(args)
    mission = load_mission(args.mission if args.mission is not None else DEFAULT_MISSION)
    vehicle_path = _vehicle_path(mission)
    url = args.connect
    autopilot = args.autopilot
    if url is None and args.backend == "mavsdk" and args.lockstep:
        raise UserError("--backend mavsdk runs in real time; drop --lockstep")
    log_path = args.log if args.log is not None else default_log_path(DEFAULT_RUNS_DIR)
    emulator: Any = None
    if url is None:
        # started first (issue 18, start-up): the child serves while this process imports the
        # flight's modules and opens the log; it is stopped below however the command ends
        autopilot = "px4" if autopilot == "auto" else autopilot
        emulator, url = _start_embedded(args, vehicle_path, autopilot)
    try:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        log = FlightLogWriter(log_path)
    except OSError as exc:
        if emulator is not None:
            emulator.stop()
        raise UserError(f"{log_path}: cannot write the log: {exc}") from None
    state["log"] = log_path
    # One clock stamps the whole log: the link's (vehicle ticks in lockstep, else monotonic).
    clock: Clock = LockstepClock() if args.lockstep else SystemClock()
    result: FlightResult | None = None
    try:
        log.metadata("command_line", {"argv": shlex.join(sys.argv)})
        log.metadata("mission", toml_metadata(mission.path))
        log.metadata("vehicle", toml_metadata(vehicle_path))
        log.metadata("software", _software())
        if emulator is not None:
            log.event(clock.monotonic_ns(), "info", f"built-in emulator ({autopilot}) on {url}")
        law, gains_meta = _make_law(args, mission)
        log.metadata("law", {"name": law.name})
        log.metadata("gains", gains_meta)
        config = _flight_config(args, mission, autopilot, embedded=emulator is not None)
        if args.backend == "mavsdk":
            result = _fly_mavsdk(url, law, config, args, log)
        else:
            result = _fly_pymavlink(url, law, config, args, log, emulator is not None, clock)
    except UserError as exc:  # LinkError (exit 3) is one too
        log.event(clock.monotonic_ns(), "error", str(exc))
        raise
    finally:
        if emulator is not None:
            emulator.stop()
        log.close()
    assert result is not None
    result.log = str(log_path)
    _print_result(result, args.json)
    if not result.completed:
        detail = f": {result.abort_detail}" if result.abort_detail else ""
        if result.exit_code == EXIT_LINK:  # the preflight's wait: "vehicle not ready: ..."
            print(f"gcs fly: error: {result.abort_reason}{detail}", file=sys.stderr)
        else:
            what = "vehicle refused" if result.exit_code == EXIT_REFUSED else "flight aborted"
            print(f"gcs fly: error: {what}: {result.abort_reason}{detail}", file=sys.stderr)
    return int(result.exit_code)


def default_log_path(runs_dir: Path) -> Path:
    """runs/YYYYmmdd-HHMMSS.mcap (local time), or -2, -3, ... after it when a flight started in
    the same second already has that name: the file is created here (O_EXCL), so two flights at
    once never write over each other's log."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    runs_dir.mkdir(parents=True, exist_ok=True)
    for n in range(1, 1000):
        path = runs_dir / (f"{stamp}.mcap" if n == 1 else f"{stamp}-{n}.mcap")
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
        except FileExistsError:
            continue
        return path
    return runs_dir / f"{stamp}-{os.getpid()}.mcap"


def _vehicle_path(mission: Mission) -> Path:
    from flightdefs.paths import resolve_vehicle_path

    return resolve_vehicle_path(mission.vehicle, Path(mission.path).parent)


def _make_law(args: argparse.Namespace, mission: Mission) -> tuple[ControlLaw, dict[str, str]]:
    from gcs.flightlog import toml_metadata
    from gcs.laws import make_law
    from gcs.laws.gains import DEFAULT_GAINS_FILE

    law = make_law(args.law, mission.vehicle_model, args.gains)
    gains_file = args.gains if args.gains is not None else DEFAULT_GAINS_FILE
    return law, toml_metadata(gains_file)


def _software() -> dict[str, str]:
    import platform

    from gcs import __version__

    out = {"flatsmc": __version__, "python": platform.python_version()}
    try:
        from importlib.metadata import version

        out["pymavlink"] = version("pymavlink")
        out["mavsdk"] = version("mavsdk")
    except Exception:  # pragma: no cover - metadata missing in odd installs
        pass
    return out


def _flight_config(
    args: argparse.Namespace, mission: Mission, autopilot: str, embedded: bool
) -> FlightConfig:
    from gcs.flight import FlightConfig, geofence_for
    from gcs.flight.config import AutopilotChoice, Pace

    return FlightConfig(
        mission=mission,
        rate_hz=args.rate,
        lockstep=args.lockstep,
        autopilot=cast(AutopilotChoice, autopilot),  # argparse choices
        allow_set_params=args.yes,
        allow_torque_control=args.allow_torque_control or embedded,
        max_pos_err_m=args.max_error,
        stale_after_s=args.stale_after,
        max_loop_delay_s=args.max_delay,
        geofence=geofence_for(mission, args.fence_radius, args.fence_height),
        invert_thr_mdl_fac=args.invert_thr_mdl_fac,
        hover_thrust_norm=args.hover_thrust,
        status=not args.no_status and not args.json and sys.stderr.isatty(),
        preflight_timeout_s=args.preflight_timeout,
        ekf_origin=ekf_origin(args),
        link_capacity_bytes_s=link_capacity_bytes_s(args),
        estimate_hover=not args.no_hover_estimate,
        pace=cast(Pace, args.pace),  # argparse choices
    )


def _fly_pymavlink(
    url: str, law: ControlLaw, config: FlightConfig, args: argparse.Namespace,
    log: FlightLogWriter, embedded: bool, clock: Clock,
) -> FlightResult:  # fmt: skip
    from gcs.errors import UserError
    from gcs.flight.core import FlightCore
    from gcs.flight.pymavlink_port import PymavlinkPort
    from gcs.link import MavlinkLink, open_transport
    from gcs.link.signing import explain, open_signed

    transport = open_signed(open_transport(url, args.connect_timeout), _signing(args))
    link = MavlinkLink(transport, clock=clock)
    try:
        port = PymavlinkPort(link, config, log, is_emulator=embedded)
        core = FlightCore(port, law, config.mission.vehicle_model, config, log)
        return core.run(args.connect_timeout)
    except UserError as exc:  # say when signing (a wrong or missing key) is the likely cause
        raise explain(exc, transport, link.last_heartbeat) from None
    finally:
        link.close()


def _fly_mavsdk(
    url: str, law: ControlLaw, config: FlightConfig, args: argparse.Namespace,
    log: FlightLogWriter,
) -> FlightResult:  # fmt: skip
    from gcs.errors import UserError
    from gcs.flight.core import FlightCore
    from gcs.flight.mavsdk_port import MavsdkPort

    if law.output_kind != "attitude":
        raise UserError(f"--backend mavsdk flies attitude laws only; {law.name} sends torques")
    port = MavsdkPort(url, config, log)
    try:
        core = FlightCore(port, law, config.mission.vehicle_model, config, log)
        return core.run(args.connect_timeout)
    finally:
        port.close()


def _start_embedded(args: argparse.Namespace, vehicle_path: Path, autopilot: str) -> Any:
    """The built-in emulator on a free loopback port; returns (emulator, url to connect).

    The emulator as hard as the real autopilots (docs/emulator.md): its clock at an uptime
    drawn from its seed, the estimator's warm-up (PX4 5 s, ArduCopter 40 s), the hover
    parameter the nominal vehicle's (--hover-true: the truth's), --param on top."""
    from gcs.errors import UserError

    try:
        from sitl_plant.endpoint import Emulator, EmulatorConfig, EmulatorError
        from sitl_plant.link_impairment import ImpairmentConfig
    except ImportError as exc:  # pragma: no cover - emulator not installed
        raise UserError(f"the built-in emulator is not available: {exc}") from None
    try:
        link = ImpairmentConfig(delay_ns=int(args.delay_ms * 1e6))
        cfg = EmulatorConfig(
            listen="udpin:127.0.0.1:0",
            autopilot=autopilot,
            vehicle=str(vehicle_path),
            lockstep=args.lockstep,
            lockstep_rate_hz=args.rate,  # one setpoint = one control period
            perturb_mass_pct=args.perturb,
            perturb_inertia_pct=args.perturb,
            noise=args.noise,
            uplink=link,
            downlink=link,
            hover_param="true" if args.hover_true else "configured",
            params=emulator_params(args),
        )
        emulator = Emulator(cfg, signing_key=_signing(args))
    except (EmulatorError, ValueError) as exc:
        raise UserError(f"built-in emulator: {exc}") from None
    # lockstep: the emulator in its own process, so physics and the GCS do not share one GIL
    url = emulator.start_process() if args.lockstep else emulator.start()
    port = url.rpartition(":")[2]
    return emulator, f"udpout:127.0.0.1:{port}"


def _signing(args: argparse.Namespace, allowed: bool = True, refusal: str = "") -> Any:
    """The `--signing-key` key (None without the option); UserError (exit 2) when unusable."""
    from gcs.errors import UserError
    from gcs.link.signing import load_signing_key

    if args.signing_key is None:
        return None
    if not allowed:
        raise UserError(refusal)
    return load_signing_key(args.signing_key)


def _print_result(result: FlightResult, as_json: bool) -> None:
    if as_json:
        print(json.dumps(result.to_json()))
        return
    status = "completed" if result.completed else f"ABORTED: {result.abort_reason}"
    if result.abort_detail:
        status += f" ({result.abort_detail})"
    lines = [
        f"flight {status}",
        f"  autopilot {result.autopilot}, law {result.law}, "
        f"{'lockstep' if result.lockstep else 'real time'}, {result.wall_time_s:.1f} s wall",
        f"  phases   {' -> '.join(p['phase'] for p in result.phases)}",
        f"  tracking RMS {result.rms_pos_err_m * 100:.1f} cm, max "
        f"{result.max_pos_err_m * 100:.1f} cm over {result.track_steps} steps",
        f"  rate     {result.setpoint_rate_hz:.1f} Hz, jitter p50 {result.send_jitter_p50_ms:.2f}"
        f" ms p99 {result.send_jitter_p99_ms:.2f} ms, {result.deadline_misses} missed deadlines",
        f"  link     in {result.messages_in}, out {result.messages_out}, lost "
        f"{result.messages_lost}, latency {result.latency_ms:.1f} ms",
    ]
    if result.failsafes:
        lines.append(f"  failsafes {'; '.join(result.failsafes)}")
    lines.append(f"  log      {result.log}")
    print("\n".join(lines))
