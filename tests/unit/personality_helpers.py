"""In-process emulator helpers shared by the personality unit tests (no sockets).

Test modules must not import each other; the PX4 and ArduPilot personality tests both drive an
`Emulator` by injecting messages and reading what it sent, so those few steps live here.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mav

from sitl_plant.endpoint import LENIENT_SETTINGS, Emulator, EmulatorConfig


def make_emulator(autopilot: str, *, hardened: bool = False, **kw: object) -> Emulator:
    """A lockstep emulator that records what it sends in `outgoing` instead of a socket.

    `hardened=False` pins LENIENT_SETTINGS (clock at 0, estimator ready, true hover thrust)
    unless a test gives them itself; `hardened=True` uses the emulator's defaults.
    """
    settings = {} if hardened else dict(LENIENT_SETTINGS)
    settings.update(kw)
    em = Emulator(EmulatorConfig(autopilot=autopilot, lockstep=True, **settings))
    em.outgoing = []
    return em


def sent(em: Emulator, name: str) -> list[object]:
    """The messages of type `name` the emulator has sent so far, oldest first."""
    assert em.outgoing is not None
    return [m for m in em.outgoing if m.get_type() == name]


def command_result(em: Emulator, command: int, *p: float) -> int:
    """Inject COMMAND_LONG(command, p..., zero-padded to 7) and return the last ACK's result."""
    params = list(p) + [0.0] * (7 - len(p))
    em.inject(mav.MAVLink_command_long_message(1, 1, command, 0, *params))
    acks = [a for a in sent(em, "COMMAND_ACK") if a.command == command]  # type: ignore[attr-defined]
    return int(acks[-1].result)  # type: ignore[attr-defined]


def run_for(em: Emulator, seconds: float) -> None:
    """Advance the emulator by `seconds` of vehicle time in lockstep periods."""
    for _ in range(round(seconds * 1e9 / em.config.lockstep_period_ns)):
        em.step()


def elapsed_s(em: Emulator) -> float:
    """Vehicle seconds since the emulator started."""
    return (em.personality.t_ns - em.personality.t_start_ns) * 1e-9


def texts(em: Emulator) -> list[str]:
    """Every STATUSTEXT sent so far, oldest first, chunked ones (id != 0) joined."""
    out: list[str] = []
    open_ids: dict[int, int] = {}  # id -> index in out
    for m in sent(em, "STATUSTEXT"):
        text, text_id = str(m.text), int(m.id)  # type: ignore[attr-defined]
        if text_id and text_id in open_ids:
            out[open_ids[text_id]] += text
        else:
            out.append(text)
            if text_id:
                open_ids[text_id] = len(out) - 1
        if text_id and len(text) < 50:
            open_ids.pop(text_id, None)
    return out


def attitude_target(em: Emulator, q: tuple[float, ...], thrust: float, mask: int = 7) -> None:
    """One SET_ATTITUDE_TARGET (a lockstep tick)."""
    em.inject(mav.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q), 0, 0, 0, thrust))
