"""The safety envelope shared by every command that moves the arm.

- Signals: the first Ctrl-C (SIGINT) or SIGTERM trips an operator stop (zero velocity at once,
  through the latch); the command then saves its run and exits. A second signal while that stop
  and save are under way is ignored for up to ``grace_s``; after that, one more exits at once
  (after zeroing the pacer again).
- Real hardware: before anything moves, say what will move and ask; ``--yes`` skips the
  question; with no terminal and no ``--yes``, refuse.
"""

from __future__ import annotations

import asyncio
import os
import signal
import sys
import time
from collections.abc import Callable

from hapex.config import Profile
from hapex.core.control import StopReason
from hapex.errors import UserError
from hapex.runtime.stop import StopLatch


class SignalGuard:
    def __init__(
        self,
        latch: StopLatch,
        now_s: Callable[[], float],
        on_force_exit: Callable[[], None] = lambda: None,
        grace_s: float = 5.0,
        say: Callable[[str], None] = lambda m: print(m, file=sys.stderr, flush=True),
    ) -> None:
        self.latch = latch
        self.now_s = now_s
        self.on_force_exit = on_force_exit
        self.grace_s = grace_s
        self.say = say
        self.count = 0
        self.first_wall_s: float | None = None
        self.signal_name = ""
        self._loop: asyncio.AbstractEventLoop | None = None

    @property
    def interrupted(self) -> bool:
        return self.count > 0

    def handle(self, signum: int) -> None:
        name = signal.Signals(signum).name
        self.count += 1
        if self.count == 1:
            self.first_wall_s = time.monotonic()
            self.signal_name = name
            self.latch.trip(StopReason.OPERATOR, self.now_s(), f"{name} from the operator")
            self.say(
                f"hapex: {name}: stopping the arm and saving the run (again after "
                f"{self.grace_s:g} s to quit at once)"
            )
            return
        assert self.first_wall_s is not None
        if time.monotonic() - self.first_wall_s < self.grace_s:
            self.say(f"hapex: {name} ignored: still stopping and saving")
            return
        self.say(f"hapex: {name}: quitting now")
        self.on_force_exit()
        os._exit(130)

    def install(self) -> None:
        self._loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._loop.add_signal_handler(sig, self.handle, sig)

    def uninstall(self) -> None:
        if self._loop is None:
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._loop.remove_signal_handler(sig)
            except (ValueError, RuntimeError):
                pass
        self._loop = None


def confirm_motion(
    profile: Profile,
    what: str,
    yes: bool,
    dry_run: bool,
    ask: Callable[[str], str] = input,
    isatty: bool | None = None,
) -> None:
    """On real hardware, say what will move and ask before moving (simulated rig: no question)."""
    if profile.drivers.is_simulated or dry_run:
        return
    message = (
        f"About to move the REAL arm ({profile.drivers.arm.value}) with profile "
        f"{profile.name!r}: {what}. Keep the area clear and the emergency stop in reach."
    )
    if yes:
        print(message, file=sys.stderr)
        return
    tty = sys.stdin.isatty() if isatty is None else isatty
    if not tty:
        raise UserError(
            "refusing to move real hardware without a terminal to confirm on; "
            "pass --yes to confirm in advance"
        )
    answer = ask(message + " Type 'yes' to continue: ")
    if answer.strip().lower() not in ("y", "yes"):
        raise UserError("not confirmed: nothing moved")
