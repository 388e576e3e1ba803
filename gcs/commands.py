"""The MAVLink command protocol, sender side, as a pure state machine.

A command is sent, then re-sent with `confirmation` + 1 every `timeout_s`
until a COMMAND_ACK from the target arrives or `retries` are used up.
IN_PROGRESS extends the wait (devguide). Time is injected: `due(now_s)` says
what to (re)send, `ack(...)` settles a command.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from protocol.mavlink import MAV_RESULT_IN_PROGRESS


@dataclass
class PendingCommand:
    target_sysid: int
    command: int
    params: tuple[float, float, float, float, float, float, float]
    first_sent_s: float
    last_sent_s: float
    confirmation: int = 0
    result: int | None = None
    in_progress: bool = False


@dataclass
class CommandTracker:
    timeout_s: float = 0.5
    in_progress_timeout_s: float = 3.0
    retries: int = 3
    pending: dict[tuple[int, int], PendingCommand] = field(default_factory=dict)
    done: list[PendingCommand] = field(default_factory=list)
    failed: list[PendingCommand] = field(default_factory=list)

    def submit(
        self, now_s: float, target_sysid: int, command: int, params: tuple[float, ...]
    ) -> PendingCommand:
        """A new command (replacing an unfinished one of the same kind to the same target)."""
        p = tuple(params) + (0.0,) * (7 - len(params))
        cmd = PendingCommand(target_sysid, command, p[:7], now_s, now_s)  # type: ignore[arg-type]
        self.pending[(target_sysid, command)] = cmd
        return cmd

    def due(self, now_s: float) -> list[PendingCommand]:
        """Commands to (re)send now; expired ones move to `failed`."""
        out = []
        for key, cmd in list(self.pending.items()):
            wait = self.in_progress_timeout_s if cmd.in_progress else self.timeout_s
            if now_s - cmd.last_sent_s < wait:
                continue
            if cmd.confirmation >= self.retries:
                del self.pending[key]
                self.failed.append(cmd)
                continue
            cmd.confirmation += 1
            cmd.last_sent_s = now_s
            out.append(cmd)
        return out

    def ack(
        self, now_s: float, from_sysid: int, command: int, result: int
    ) -> PendingCommand | None:
        cmd = self.pending.get((from_sysid, command))
        if cmd is None:
            return None  # late duplicate ACK, or not ours
        if result == MAV_RESULT_IN_PROGRESS:
            cmd.in_progress = True
            cmd.last_sent_s = now_s
            return cmd
        cmd.result = result
        del self.pending[(from_sysid, command)]
        self.done.append(cmd)
        return cmd

    def idle(self) -> bool:
        return not self.pending
