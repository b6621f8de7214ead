"""COMMAND_LONG requests and the tracker that resends each until its own COMMAND_ACK.

A `Command` is a request before addressing; `CommandTracker` (pure: times are arguments)
keeps one command per id in flight, since a COMMAND_ACK names only the id, and resends it
until acknowledged or given up (MAVLINK.md "Commands").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.mavlink.enums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    mode_name,
)
from companion.mavlink.messages import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_IN_PROGRESS,
    MAV_RESULT_NAMES,
    CommandAck,
)


@dataclass(frozen=True, slots=True)
class Command:
    """A COMMAND_LONG before addressing: id and its seven parameters."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    label: str

    def message(self, target_system: int, target_component: int, confirmation: int) -> Any:
        return mavlink.MAVLink_command_long_message(
            target_system, target_component, self.command, confirmation & 0xFF, *self.params
        )


def _params(*values: float) -> tuple[float, float, float, float, float, float, float]:
    padded = (*values, *(0.0,) * (7 - len(values)))
    return (
        padded[0],
        padded[1],
        padded[2],
        padded[3],
        padded[4],
        padded[5],
        padded[6],
    )


def set_message_interval(message_id: int, rate_hz: float, label: str) -> Command:
    """MAV_CMD_SET_MESSAGE_INTERVAL: p1 = message id, p2 = interval in microseconds."""
    return Command(
        MAV_CMD_SET_MESSAGE_INTERVAL,
        _params(message_id, round(1e6 / rate_hz)),
        f"{label} at {rate_hz:g} Hz",
    )


def request_message(message_id: int, label: str) -> Command:
    """MAV_CMD_REQUEST_MESSAGE: p1 = message id."""
    return Command(MAV_CMD_REQUEST_MESSAGE, _params(message_id), f"request {label}")


def set_mode(mode: int) -> Command:
    """MAV_CMD_DO_SET_MODE, p1 = 1 (custom mode enabled), p2 = ArduSub mode number."""
    return Command(
        MAV_CMD_DO_SET_MODE,
        _params(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode),
        f"mode {mode_name(mode)}",
    )


def arm(armed: bool) -> Command:
    """MAV_CMD_COMPONENT_ARM_DISARM, p1 = 1 arm / 0 disarm (never forced)."""
    return Command(
        MAV_CMD_COMPONENT_ARM_DISARM, _params(1.0 if armed else 0.0), "arm" if armed else "disarm"
    )


#: Longest text sent as chunks (MAVLink 2 STATUSTEXT `id` / `chunk_seq`): 5 chunks.

@dataclass(slots=True)
class _Pending:
    command: Command
    first_s: float
    last_s: float
    tries: int
    sent: bool = True  # False: queued behind another command with its id


@dataclass(frozen=True, slots=True)
class CommandOutcome:
    """A command's end: acknowledged with `result`, or unanswered (`result` None)."""

    command: Command
    result: int | None

    @property
    def accepted(self) -> bool:
        return self.result == MAV_RESULT_ACCEPTED

    def describe(self) -> str:
        if self.result is None:
            return f"{self.command.label}: no COMMAND_ACK"
        return f"{self.command.label}: {MAV_RESULT_NAMES.get(self.result, self.result)}"


class CommandTracker:
    """Sends COMMAND_LONGs and resends them until a COMMAND_ACK (MAVLINK.md: clients resend
    every 0.5 s; duplicates are harmless). An ack carries only the command id, so one
    command per id is in flight at a time: another with the same id (the four
    SET_MESSAGE_INTERVALs of a connection) waits until the first is answered or given up,
    and an ack resolves the command in flight. (With several in flight, a lost ack of one
    was taken by another's, and the one whose ack was lost was never resent: over a lossy
    radio a stream could stay at its default rate.) Pure: returns messages, takes times."""

    def __init__(
        self, target_system: int, target_component: int, *, timeout_s: float, retries: int
    ) -> None:
        self.target_system = target_system
        self.target_component = target_component
        self.timeout_s = timeout_s
        self.retries = retries
        self._pending: list[_Pending] = []

    def submit(self, command: Command, now_s: float) -> Any | None:
        """Track `command`, replacing a pending identical one; return its first message, or
        None while another command with its id is in flight (`poll` sends it after)."""
        self._pending = [p for p in self._pending if p.command != command]
        queued = self._in_flight(command.command) is not None
        self._pending.append(_Pending(command, now_s, now_s, 0, sent=not queued))
        if queued:
            return None
        return command.message(self.target_system, self.target_component, 0)

    def _in_flight(self, command_id: int) -> _Pending | None:
        return next((p for p in self._pending if p.sent and p.command.command == command_id), None)

    def pending(self, command: Command) -> bool:
        return any(p.command == command for p in self._pending)

    def on_ack(self, ack: CommandAck) -> CommandOutcome | None:
        if ack.result == MAV_RESULT_IN_PROGRESS:
            return None
        p = self._in_flight(ack.command)
        if p is None:
            return None
        self._pending.remove(p)
        return CommandOutcome(p.command, ack.result)

    def poll(self, now_s: float) -> tuple[list[Any], list[CommandOutcome]]:
        """(messages to resend, commands that ran out of tries)."""
        resend: list[Any] = []
        failed: list[CommandOutcome] = []
        for p in list(self._pending):
            if not p.sent:
                if self._in_flight(p.command.command) is None:  # its turn
                    p.sent, p.first_s, p.last_s = True, now_s, now_s
                    resend.append(p.command.message(self.target_system, self.target_component, 0))
                continue
            if now_s - p.last_s < self.timeout_s:
                continue
            if p.tries >= self.retries:
                self._pending.remove(p)
                failed.append(CommandOutcome(p.command, None))
                continue
            p.tries += 1
            p.last_s = now_s
            resend.append(p.command.message(self.target_system, self.target_component, p.tries))
        return resend, failed

    def clear(self) -> None:
        self._pending.clear()
