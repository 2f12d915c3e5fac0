"""``hapex jog``: move the stick tip by steps along the base axes, with contact stops.

Commands (keys in the interactive view, words in ``--script``):

    x+ x- y+ y- z+ z-    one step along that base axis (``x+3``: three steps as one move)
    step=0.02            step length in metres (default 0.01)
    stop                 latched emergency stop (nothing moves until ``reset``)
    reset                clear a latched stop (the operator's explicit reset)
    wait=0.5             pause, seconds

Every move is collision-checked against the robot body, runs under the contact monitor and
stops like exploration does: on contact the arm stops at once and backs out to where the move
started. Orientation is held as it was when jog started.
"""

from __future__ import annotations

import re
from collections.abc import AsyncIterator
from dataclasses import dataclass, field

import numpy as np

from hapex.core.control import StopReason
from hapex.errors import UserError
from hapex.runtime.motion import MoveKind
from hapex.runtime.rig import Rig

AXES = {"x": 0, "y": 1, "z": 2}
_MOVE = re.compile(r"^([xyz])([+-])(\d*)$")
MAX_STEP_M = 0.10


@dataclass(frozen=True)
class JogCommand:
    kind: str  # move, step, stop, reset, wait, quit
    axis: int = 0
    sign: float = 1.0
    count: int = 1
    value: float = 0.0


def parse_command(token: str) -> JogCommand:
    t = token.strip().lower()
    m = _MOVE.match(t)
    if m:
        return JogCommand(
            "move", AXES[m.group(1)], 1.0 if m.group(2) == "+" else -1.0, int(m.group(3) or 1)
        )
    if t in ("stop", "reset", "quit", "q"):
        return JogCommand("quit" if t == "q" else t)
    for key in ("step", "wait"):
        if t.startswith(key + "="):
            try:
                v = float(t.split("=", 1)[1])
            except ValueError:
                raise UserError(f"jog: bad number in {token!r}") from None
            if key == "step" and not 0.0 < v <= MAX_STEP_M:
                raise UserError(f"jog: step must be in (0, {MAX_STEP_M}] m, got {v}")
            if key == "wait" and not 0.0 <= v <= 60.0:
                raise UserError(f"jog: wait must be in [0, 60] s, got {v}")
            return JogCommand(key, value=v)
    raise UserError(
        f"jog: unknown command {token!r} (x+ x- y+ y- z+ z-, step=M, stop, reset, wait=S, q)"
    )


def parse_script(text: str) -> list[JogCommand]:
    return [parse_command(tok) for tok in text.replace(",", " ").split() if tok]


@dataclass
class JogLog:
    moves: int = 0
    contacts: int = 0
    refused: list[str] = field(default_factory=list)
    events: list[str] = field(default_factory=list)


class Jogger:
    def __init__(self, rig: Rig, step_m: float = 0.01, speed_mps: float | None = None) -> None:
        self.rig = rig
        self.step_m = step_m
        self.speed_mps = speed_mps or rig.profile.motion.probe_speed_mps
        self.log = JogLog()
        q = rig.executor.measured_q()
        self.rotation = rig.model.fk_tip(q)[:3, :3].copy()

    def say(self, msg: str) -> None:
        self.log.events.append(msg)

    async def execute(self, cmd: JogCommand) -> bool:
        """Run one command; False when the operator quits."""
        rig = self.rig
        if cmd.kind == "quit":
            return False
        if cmd.kind == "step":
            self.step_m = cmd.value
            self.say(f"step {self.step_m * 100:.1f} cm")
            return True
        if cmd.kind == "wait":
            await rig.clock.sleep(cmd.value)
            return True
        if cmd.kind == "stop":
            rig.latch.trip(StopReason.EMERGENCY_STOP, rig.clock.now_s(), "operator stop")
            self.say("STOP latched: 'reset' to move again")
            return True
        if cmd.kind == "reset":
            rig.latch.reset(emergency=True)
            self.say("stop reset")
            return True
        if rig.latch.tripped:
            ev = rig.latch.event
            self.say(f"refused: stop latched ({ev.reason.value if ev else ''}); 'reset' first")
            self.log.refused.append("latched")
            return True
        ex = rig.executor
        start = ex.tip_m()
        target = start.copy()
        target[cmd.axis] += cmd.sign * cmd.count * self.step_m
        out = await ex.move_line(target, self.speed_mps, MoveKind.JOG, rotation_ref=self.rotation)
        self.log.moves += 1
        if out.contact is not None:
            self.log.contacts += 1
            self.say(f"contact: {out.stop.detail if out.stop else ''}; backing out")
            rig.latch.reset()
            back = await ex.move_line(
                start, self.speed_mps, MoveKind.RETRACT, rotation_ref=self.rotation
            )
            if not back.reached:
                self.say("could not back out: stop latched")
        elif not out.reached:
            ev = out.stop
            reason = f"{ev.reason.value}: {ev.detail}" if ev else "not reached"
            self.log.refused.append(reason)
            self.say(f"stopped: {reason}")
            if ev is not None and ev.reason is not StopReason.EMERGENCY_STOP:
                rig.latch.reset()
        else:
            self.say(f"tip at {np.round(ex.tip_m(), 4).tolist()} m")
        return True

    async def run(self, commands: AsyncIterator[JogCommand]) -> JogLog:
        async for cmd in commands:
            if not await self.execute(cmd):
                break
        return self.log
