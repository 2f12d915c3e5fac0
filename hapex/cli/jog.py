"""``hapex jog``: drive the stick tip by steps, on the simulated rig by default."""

from __future__ import annotations

import asyncio
import json
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import typer
from rich.console import Console, Group
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from hapex.cli.options import load_profile
from hapex.errors import UserError
from hapex.ui.refresh import live_display

if TYPE_CHECKING:
    from hapex.runtime.jog_session import Jogger

KEYS = {
    "w": "x+",
    "s": "x-",
    "a": "y+",
    "d": "y-",
    "r": "z+",
    "f": "z-",
    "W": "x+10",
    "S": "x-10",
    "A": "y+10",
    "D": "y-10",
    "R": "z+10",
    "F": "z-10",
    " ": "stop",
    "u": "reset",
    "q": "q",
}
STEPS_M = (0.005, 0.01, 0.02, 0.05, 0.10)
HELP = (
    "w/s x±  a/d y±  r/f z±  (capitals: 10 steps in one move)  [ ] step  "
    "space STOP  u reset  q quit"
)


def register(app: typer.Typer) -> None:
    app.command("jog")(jog)


def jog(
    profile: str = typer.Option("sim", "--profile", help="profile name or path"),
    world: str = typer.Option("", "--world", help="simulated world (default: the profile's)"),
    script: str = typer.Option("", "--script", help='commands instead of keys, e.g. "x+ x+ z-"'),
    step: float = typer.Option(0.01, "--step", help="step length, metres"),
    speed: float = typer.Option(0.0, "--speed", help="tip speed m/s (default: probe speed)"),
    fast: bool = typer.Option(False, "--fast", help="simulated clock (scripted runs)"),
    arm: str = typer.Option("", "--arm", help="arm driver override"),
    yes: bool = typer.Option(False, "--yes", help="confirm motion of real hardware in advance"),
    json_out: bool = typer.Option(False, "--json", help="print a JSON summary at the end"),
    out: Path = typer.Option(None, "--out", help="run folder (default runs/<time>-jog)"),
    record: bool = typer.Option(
        True, "--record/--no-record", help="write the Rerun recording run.rrd (hapex view)"
    ),
) -> None:
    """Move the stick tip by steps along the base axes; contact stops the arm."""
    from hapex.runtime.jog_session import MAX_STEP_M, JogRequest, parse_script, run_jog
    from hapex.runtime.safety import sigterm_as_interrupt

    if not 0.0 < step <= MAX_STEP_M:
        raise UserError(f"--step must be in (0, {MAX_STEP_M}] m")
    if speed < 0 or speed > 0.2:
        raise UserError("--speed must be at most 0.2 m/s (the JACO2 Cartesian limit)")
    commands = parse_script(script) if script else None
    if fast and commands is None:
        raise UserError("--fast is for scripted jogs (--script)")
    if commands is None and not sys.stdin.isatty():
        raise UserError('hapex jog needs a terminal for keys, or --script "x+ y- ..."')
    prof = load_profile(profile)
    console = Console(stderr=True)
    req = JogRequest(
        profile=prof,
        world=world or prof.world,
        commands=tuple(commands) if commands is not None else None,
        step_m=step,
        speed_mps=speed or None,
        fast=fast,
        arm=arm,
        yes=yes,
        out=out,
        record=record,
    )

    async def keys(jogger: Jogger) -> None:
        await _interactive(jogger, console)

    with sigterm_as_interrupt():
        summary = run_jog(req, interactive=keys if commands is None else None)
    if json_out:
        print(json.dumps(summary))
    else:
        for e in summary["events"]:
            print(e)
        print(f"run saved in {summary['run_dir']}")
    sys.stdout.flush()
    if summary["exit_code"]:
        raise typer.Exit(summary["exit_code"])


async def _interactive(jogger: Jogger, console: Console) -> None:
    import termios
    import tty

    from hapex.runtime.jog_session import parse_command

    loop = asyncio.get_running_loop()
    keys: asyncio.Queue[str] = asyncio.Queue()
    fd = sys.stdin.fileno()
    old = termios.tcgetattr(fd)
    stop_reader = threading.Event()

    def stop_key() -> None:
        # On the loop: keys typed before STOP are dropped, not run after it.
        while not keys.empty():
            keys.get_nowait()
        keys.put_nowait(" ")

    def reader() -> None:
        while not stop_reader.is_set():
            ch = sys.stdin.read(1)
            if ch == "":  # end of input: the terminal is gone
                return
            if ch == " ":
                # STOP acts here, at once, not after the running move and the queued keys.
                jogger.stop_now()
                loop.call_soon_threadsafe(stop_key)
                continue
            loop.call_soon_threadsafe(keys.put_nowait, ch)
            if ch == "q":
                return

    tty.setcbreak(fd)
    threading.Thread(target=reader, daemon=True).start()

    def screen() -> Panel:
        return jog_panel(jogger)

    try:
        scheduling = lambda: getattr(jogger.rig.clock, "scheduling", None)  # noqa: E731
        with live_display(screen, console, 8.0, scheduling):
            while not jogger.quit_requested():
                try:
                    ch = await asyncio.wait_for(keys.get(), timeout=0.1)
                except TimeoutError:
                    continue  # look at quit_requested (a signal) again
                if ch in "[]":
                    i = min(range(len(STEPS_M)), key=lambda k: abs(STEPS_M[k] - jogger.step_m))
                    i = max(0, min(len(STEPS_M) - 1, i + (1 if ch == "]" else -1)))
                    jogger.step_m = STEPS_M[i]
                    continue
                if ch not in KEYS:
                    continue
                if not await jogger.execute(parse_command(KEYS[ch])):
                    break
    finally:
        stop_reader.set()
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


def jog_panel(jogger: Jogger) -> Panel:
    """The jog screen. Rich redraws it from its own thread, so it reads only what the loop
    publishes whole: the arm's snapshot, the last force (a tuple), the latched stop (a frozen
    event), the step and the last message; never the arm (an SDK call) or the kinematics."""
    rig = jogger.rig
    snap = rig.executor.snapshot
    fx, fy, fz = rig.monitor.last_force_n
    t = Table.grid(padding=(0, 2))
    if snap is None:
        t.add_row("joints (deg)", "-")
        t.add_row("tip (m)", "-")
    else:
        t.add_row("joints (deg)", " ".join(f"{v:7.1f}" for v in np.degrees(snap.q_rad)))
        t.add_row("tip (m)", " ".join(f"{v:7.4f}" for v in snap.tip_m))
    t.add_row("force (N)", f"lateral {np.hypot(fx, fy):5.2f}  axial {abs(fz):5.2f}")
    ev = rig.latch.event
    t.add_row("stop", f"[bold red]{ev.reason.value}[/] {ev.detail}" if ev else "[green]clear[/]")
    t.add_row("step", f"{jogger.step_m * 100:.1f} cm")
    return Panel(
        Group(t, Text(jogger.last_event, style="italic"), Text(HELP, style="dim")),
        title="hapex jog",
    )
