"""COMMAND_LONG with MAVLink's retry, once, for the blocking calls of the preflight and for the
commands the flight loop keeps in the air while it goes on ticking.

MAVLink's command protocol: send with confirmation 0; without a COMMAND_ACK within the timeout,
send again with confirmation 1, 2, ...; an ACK of MAV_RESULT_IN_PROGRESS stops the retries and
the final ACK may take longer. Times here are on the link's clock (`MavlinkLink.now_ns`: the
host's monotonic clock, or the lockstep clock, which is vehicle time).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from flightdefs.mavlink_ids import MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS, MAV_RESULT_NAMES

COMMAND_TIMEOUT_S = 0.5  # per try (MAVSDK's default too)
COMMAND_RETRIES = 3  # after the first try
IN_PROGRESS_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class CommandResult:
    """The autopilot's answer to a COMMAND_LONG; `result` None: no COMMAND_ACK came at all."""

    command: int
    result: int | None

    @property
    def answered(self) -> bool:
        return self.result is not None

    @property
    def accepted(self) -> bool:
        return self.result == MAV_RESULT_ACCEPTED

    @property
    def name(self) -> str:
        if self.result is None:
            return "no COMMAND_ACK"
        return MAV_RESULT_NAMES.get(self.result, str(self.result))


def no_answer(command: int) -> CommandResult:
    return CommandResult(command, None)


class CommandRetry:
    """One COMMAND_LONG until it is answered: encodes each try, takes the final ACK, says when
    the next try is due. Pure bookkeeping: the caller sends and reads (`link` below is any
    object with `mav`, `target_system`, `target_component`, `now_ns()` and `send()`)."""

    def __init__(
        self,
        command: int,
        params: list[float] | tuple[float, ...],
        timeout_s: float = COMMAND_TIMEOUT_S,
        retries: int = COMMAND_RETRIES,
        in_progress_timeout_s: float = IN_PROGRESS_TIMEOUT_S,
    ) -> None:
        self.command = command
        self.params = ([float(v) for v in params] + [0.0] * 7)[:7]
        self.timeout_ns = int(timeout_s * 1e9)
        self.retries = retries
        self.in_progress_timeout_ns = int(in_progress_timeout_s * 1e9)
        self.tries = 0
        self.sent_ns = 0  # link clock of the latest try (or of the IN_PROGRESS answer)
        self.in_progress = False
        self.result: CommandResult | None = None

    def send(self, link: Any) -> None:
        """Send the next try (confirmation = tries so far)."""
        self.sent_ns = link.now_ns()
        link.send(
            link.mav.command_long_encode(
                link.target_system, link.target_component, self.command, self.tries, *self.params
            )
        )
        self.tries += 1

    def take(self, msg: Any, now_ns: int) -> bool:
        """Consume `msg` if it answers this command; True once the final answer is in."""
        if self.result is not None or msg.get_type() != "COMMAND_ACK":
            return self.result is not None
        if msg.command != self.command:
            return False
        if msg.result == MAV_RESULT_IN_PROGRESS:
            self.in_progress, self.sent_ns = True, now_ns
            return False
        self.result = CommandResult(self.command, int(msg.result))
        return True

    def deadline_ns(self) -> int:
        """When the current try (or the IN_PROGRESS wait) runs out, on the link clock."""
        wait = self.in_progress_timeout_ns if self.in_progress else self.timeout_ns
        return self.sent_ns + wait

    def overdue(self, link: Any) -> None:
        """The current try ran out: send the next one, or record that nothing answered."""
        if self.result is not None:
            return
        if self.in_progress or self.tries > self.retries:
            self.result = no_answer(self.command)
        else:
            self.send(link)

    def service(self, link: Any, msgs: list[Any]) -> None:
        """The flight loop's non-blocking step: take an answer from `msgs`, else re-send when
        the try is past its timeout (strictly after, as the loop checks once per tick)."""
        if self.result is not None:
            return
        now_ns = link.now_ns()
        for m in msgs:
            if self.take(m, now_ns):
                return
        if link.now_ns() - self.deadline_ns() > 0:
            self.overdue(link)
