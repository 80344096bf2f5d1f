"""`sitl-plant`: the built-in MAVLink vehicle as its own process.

Example:
    sitl-plant --listen udpin:127.0.0.1:14550 --autopilot px4 --lockstep --lockstep-rate 250
    sitl-plant --lockstep --log vehicle.mcap   # every frame in/out and the true state
    sitl-plant --autopilot ardupilot --no-gps --estimator-error --baud 57600
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import replace

from sitl_plant.endpoint import DEFAULT_LISTEN, Emulator, EmulatorConfig, EmulatorError
from sitl_plant.lifecycle import StopSignals
from sitl_plant.link_impairment import BurstLoss, ImpairmentConfig


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sitl-plant",
        description="Quadrotor emulator speaking MAVLink like PX4 or ArduPilot.",
        epilog="example: sitl-plant --listen udpin:127.0.0.1:14550 --autopilot ardupilot "
        "--lockstep --lockstep-rate 250 --perturb-mass 20",
    )
    p.add_argument("--listen", default=DEFAULT_LISTEN, help="udpin:|udpout:|tcpin:HOST:PORT")
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    p.add_argument("--vehicle", default="ardrone", help="bundled vehicle name or FILE.toml")
    p.add_argument("--lockstep", action="store_true", help="advance time only on setpoints")
    p.add_argument("--lockstep-rate", type=float, default=100.0, metavar="HZ",
                   help="vehicle time per lockstep tick = 1/HZ (default 100)")  # fmt: skip
    p.add_argument("--speed", type=float, default=1.0, help="real-time factor when free running")
    p.add_argument("--perturb-mass", type=float, default=0.0, metavar="PCT")
    p.add_argument("--perturb-inertia", type=float, default=0.0, metavar="PCT")
    p.add_argument("--noise", action="store_true", help="add seeded sensor noise")
    p.add_argument("--wind", default=None, metavar="N,E[,D[,TURB]]",
                   help="mean wind NED in m/s, optional turbulence std m/s")  # fmt: skip
    p.add_argument("--loss", type=float, default=0.0, metavar="P",
                   help="independent loss probability per packet, both directions")  # fmt: skip
    p.add_argument("--loss-up", type=float, default=None, metavar="P",
                   help="the same, uplink only (GCS -> vehicle; overrides --loss)")  # fmt: skip
    p.add_argument("--loss-down", type=float, default=None, metavar="P",
                   help="the same, downlink only (vehicle -> GCS; overrides --loss)")  # fmt: skip
    p.add_argument("--burst-loss", default=None, metavar="LOSS,LEN",
                   help="Gilbert-Elliott bursty loss, both directions: LOSS of all packets lost "
                   "in runs of LEN packets on average (e.g. 0.05,10)")  # fmt: skip
    p.add_argument("--burst-loss-up", default=None, metavar="LOSS,LEN",
                   help="the same, uplink only (overrides --burst-loss)")  # fmt: skip
    p.add_argument("--burst-loss-down", default=None, metavar="LOSS,LEN",
                   help="the same, downlink only (overrides --burst-loss)")  # fmt: skip
    p.add_argument("--delay-ms", type=float, default=0.0, metavar="D")
    p.add_argument("--jitter-ms", type=float, default=0.0, metavar="J")
    p.add_argument("--duplicate", type=float, default=0.0, metavar="P")
    p.add_argument("--cut", action="append", default=[], metavar="START:DURATION",
                   help="link cut window in vehicle seconds (repeatable)")  # fmt: skip
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set an autopilot or SIM_ parameter at start-up (repeatable)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", choices=("full", "paper"), default="full")
    p.add_argument("--log", default=None, metavar="FILE.mcap",
                   help="write every MAVLink frame and the true state to an MCAP file")  # fmt: skip
    p.add_argument("--log-rate", type=float, default=50.0, metavar="HZ",
                   help="truth samples per vehicle second in --log (default 50)")  # fmt: skip
    p.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (mode 0600; 64 hex digits or a passphrase): "
                   "sign everything, accept unsigned only what the autopilot does")  # fmt: skip
    _add_hardness_options(
        p.add_argument_group("how hard the vehicle is (defaults: as the real autopilots)")
    )
    return p


def _add_hardness_options(h: argparse._ArgumentGroup) -> None:
    """The options that make the vehicle as hard to fly as the real autopilots (or not)."""
    h.add_argument("--uptime", type=float, default=None, metavar="S",
                   help="vehicle clock at start, s since boot (default: from --seed, "
                   "120..7200 s)")  # fmt: skip
    h.add_argument("--ekf-warmup", type=float, default=None, metavar="S",
                   help="s after start before the estimator has a position (default: "
                   "ArduCopter 40, PX4 5; 0 = ready at once)")  # fmt: skip
    h.add_argument("--arming-delay", type=float, default=None, metavar="S",
                   help="ArduCopter: s after arming with the motors held off "
                   "(ARMING_DELAY_SEC, default 2; PX4: none)")  # fmt: skip
    h.add_argument(
        "--no-gps",
        action="store_true",
        help="motion capture: no GPS, EKF origin only from SET_GPS_GLOBAL_ORIGIN",
    )
    h.add_argument("--hover-param", choices=("configured", "true"), default="configured",
                   help="MPC_THR_HOVER / MOT_THST_HOVER: the configured (nominal vehicle) "
                   "value (default) or the truth's")  # fmt: skip
    h.add_argument(
        "--estimator-error",
        action="store_true",
        help="correlated position/velocity errors, baro ground-effect drift, heading bias",
    )
    h.add_argument(
        "--battery-sag",
        type=float,
        default=0.0,
        metavar="PCT",
        help="thrust per command lost, %% per armed minute (default 0)",
    )
    h.add_argument(
        "--baud",
        type=float,
        default=None,
        metavar="N",
        help="serial radio: N baud each way (N/10 bytes/s), SiK-like queue",
    )


def _parse_wind(text: str | None) -> tuple[tuple[float, float, float], float]:
    if text is None:
        return (0.0, 0.0, 0.0), 0.0
    try:
        parts = [float(x) for x in text.split(",")]
    except ValueError:
        raise EmulatorError(f"--wind {text!r}: expected N,E[,D[,TURB]] numbers") from None
    if not 2 <= len(parts) <= 4:
        raise EmulatorError(f"--wind {text!r}: expected 2 to 4 numbers")
    parts += [0.0] * (4 - len(parts))
    return (parts[0], parts[1], parts[2]), parts[3]


def _parse_params(items: Sequence[str]) -> tuple[tuple[str, float], ...]:
    out = []
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out.append((name.strip().upper(), float(value)))
        except ValueError:
            raise EmulatorError(f"--param {item!r}: expected NAME=NUMBER") from None
    return tuple(out)


def parse_burst_loss(option: str, text: str | None) -> BurstLoss | None:
    """`LOSS,LEN` (mean loss fraction, mean burst length in packets) as a Gilbert-Elliott
    chain (lost in every Bad packet, never in Good)."""
    if text is None:
        return None
    try:
        loss, length = (float(x) for x in text.split(","))
    except ValueError:
        raise EmulatorError(f"{option} {text!r}: expected LOSS,LEN (e.g. 0.05,10)") from None
    try:
        return BurstLoss.from_mean(loss, length)
    except ValueError as exc:
        raise EmulatorError(f"{option} {text!r}: {exc}") from None


Links = tuple[ImpairmentConfig, ImpairmentConfig]


def _links(args: argparse.Namespace, cuts: list[tuple[int, int]]) -> Links:
    """(uplink, downlink): the shared options, with the per-direction losses."""
    both = parse_burst_loss("--burst-loss", args.burst_loss)
    up_burst = parse_burst_loss("--burst-loss-up", args.burst_loss_up) or both
    down_burst = parse_burst_loss("--burst-loss-down", args.burst_loss_down) or both
    up_loss = args.loss if args.loss_up is None else args.loss_up
    down_loss = args.loss if args.loss_down is None else args.loss_down
    try:
        shared = ImpairmentConfig(
            delay_ns=int(args.delay_ms * 1e6),
            jitter_ns=int(args.jitter_ms * 1e6),
            duplicate=args.duplicate,
            cuts_ns=tuple(cuts),
            bandwidth_bytes_s=None if args.baud is None else args.baud / 10.0,
        )
        return (
            replace(shared, loss=up_loss, burst=up_burst),
            replace(shared, loss=down_loss, burst=down_burst),
        )
    except ValueError as exc:
        raise EmulatorError(f"link impairment: {exc}") from None


def _check_finite(args: argparse.Namespace) -> None:
    """NaN/inf options would otherwise surface as a misleading range error or a traceback."""
    names = ("perturb_mass", "perturb_inertia", "delay_ms", "jitter_ms", "battery_sag",
             "uptime", "ekf_warmup", "arming_delay", "baud",
             "loss", "loss_up", "loss_down")  # fmt: skip
    for name in names:
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            raise EmulatorError(f"--{name.replace('_', '-')} {value!r}: not finite")
    if args.baud is not None and args.baud <= 0:
        raise EmulatorError(f"--baud {args.baud!r}: must be > 0")


_AS_GIVEN = {  # EmulatorConfig field: the option (argparse dest) that sets it unchanged
    "listen": "listen",
    "autopilot": "autopilot",
    "vehicle": "vehicle",
    "lockstep": "lockstep",
    "lockstep_rate_hz": "lockstep_rate",
    "speed": "speed",
    "perturb_mass_pct": "perturb_mass",
    "perturb_inertia_pct": "perturb_inertia",
    "noise": "noise",
    "seed": "seed",
    "model": "model",
    "log_path": "log",
    "log_rate_hz": "log_rate",
    "boot_uptime_s": "uptime",
    "ekf_warmup_s": "ekf_warmup",
    "arming_delay_s": "arming_delay",
    "hover_param": "hover_param",
    "estimator_error": "estimator_error",
    "battery_sag_pct_per_min": "battery_sag",
    "signing_key_file": "signing_key",
}


def config_from_args(args: argparse.Namespace) -> EmulatorConfig:
    """The configuration the parsed options describe (one-line EmulatorError if bad)."""
    _check_finite(args)
    wind, turbulence = _parse_wind(args.wind)
    cuts = []
    for item in args.cut:
        try:
            start_s, dur_s = (float(x) for x in item.split(":"))
        except ValueError:
            raise EmulatorError(f"--cut {item!r}: expected START:DURATION seconds") from None
        if not (math.isfinite(start_s) and math.isfinite(dur_s)):
            raise EmulatorError(f"--cut {item!r}: not finite")
        cuts.append((int(start_s * 1e9), int((start_s + dur_s) * 1e9)))
    uplink, downlink = _links(args, cuts)
    as_given = {field: getattr(args, option) for field, option in _AS_GIVEN.items()}
    return EmulatorConfig(
        **as_given,
        wind_ned_m_s=wind,
        wind_turbulence_m_s=turbulence,
        uplink=uplink,
        downlink=downlink,
        params=_parse_params(args.param),
        gps=not args.no_gps,
    )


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


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return main_loop(config_from_args(args))
    except EmulatorError as exc:
        print(f"sitl-plant: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
