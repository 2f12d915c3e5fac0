"""The live view of an exploration: the current layer, the stick, the force, progress and ETA.

On a terminal it is a rich ``Live`` display redrawn a few times a second by a thread of its own
(:mod:`hapex.ui.refresh`, under the run's helper scheduling policy), reading a snapshot of the
explorer's status (the run never waits for the screen). Elsewhere it prints plain lines a
person reads: one per finished layer and one per finished pass, each with the counts and the
progress. The details (every deferred cell, every contact) go to the run's ``log.txt``
(:class:`EventLog`), and to the terminal too with ``verbose``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import IO

from rich.console import Console, Group
from rich.live import Live
from rich.panel import Panel
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from hapex.core.grid import CellState
from hapex.runtime.explorer import ExplorerStatus
from hapex.runtime.realtime import SchedulingSource
from hapex.ui.refresh import live_display

GLYPH = {
    CellState.UNKNOWN: ("·", "grey50"),
    CellState.FREE: ("□", "green"),
    CellState.OCCUPIED: ("■", "bold red"),
    CellState.OUT_OF_REACH: ("×", "grey35"),
    CellState.BLOCKED: ("▒", "yellow"),
}


def render_layer(status: ExplorerStatus, d: int) -> Text:
    """Layer ``d`` as seen from the robot: width left to right (+y is left), height up."""
    grid = status.grid
    w_n, h_n, _ = grid.shape
    text = Text()
    for h in reversed(range(h_n)):
        for w in reversed(range(w_n)):
            idx = (w, h, d)
            if idx == status.current:
                text.append("◉ ", style="bold cyan")
            elif idx == status.target:
                text.append("◎ ", style="bold magenta")
            else:
                g, style = GLYPH[status.map.state(idx)]
                text.append(g + " ", style=style)
        text.append("\n")
    return text


def is_detail(event: str) -> bool:
    """Events that are details (one per cell or contact): the log, and ``--verbose``."""
    return "deferred" in event or "contact" in event or "refused" in event


def counts_text(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items()) if v)


class EventLog:
    """An observer writing every detail event once (deferred cells, contacts) and every pass's
    end to the run's log (``log.txt``), with the run's clock."""

    def __init__(self, log: Callable[[str], None]) -> None:
        self.log = log
        self._last: tuple[int, str] = (0, "")

    def __call__(self, st: ExplorerStatus) -> None:
        ev = st.last_event
        if (id(st), ev) == self._last:
            return
        self._last = (id(st), ev)
        if is_detail(ev) or ev in ("done", "pass done"):
            self.log(f"t={st.sim_time_s:.2f}s {ev}")


def progress(status: ExplorerStatus) -> tuple[int, int]:
    counts = status.map.counts()
    total = status.grid.cell_count
    return total - counts[CellState.UNKNOWN], total


class LiveView:
    """Context manager around the run; ``update(status)`` is cheap and never blocks."""

    def __init__(
        self,
        console: Console | None = None,
        plain_stream: IO[str] | None = None,
        refresh_hz: float = 4.0,
        verbose: bool = False,
        scheduling: SchedulingSource | None = None,
    ) -> None:
        self.console = console or Console(stderr=True)
        self.verbose = verbose
        self._passes_done = 0
        self._last_pass_counts = ""
        self._idle_passes = 0
        self._contacts_before = 0
        self._time_before_s = 0.0
        self._last_key: tuple[int, str] = (0, "")
        self.plain = not self.console.is_terminal
        self.quiet = self.console.quiet
        self.plain_stream = plain_stream or sys.stderr
        self.refresh_hz = refresh_hz
        self._status: ExplorerStatus | None = None
        self._live: Live | None = None
        self._display: AbstractContextManager[Live] | None = None
        self._scheduling = scheduling
        self._t0 = time.monotonic()
        self._last_event = ""
        self._done_layers: set[int] = set()

    def __enter__(self) -> LiveView:
        if not self.plain and not self.quiet:
            self._display = live_display(
                self._render, self.console, self.refresh_hz, self._scheduling
            )
            self._live = self._display.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._display is not None:
            self._display.__exit__(None, None, None)

    def update(self, status: ExplorerStatus) -> None:
        self._status = status
        if self.quiet:
            return
        if self.plain:
            self._plain_update(status)
        elif self.verbose and self._live is not None and is_detail(status.last_event):
            ev = status.last_event
            if ev != self._last_event:
                self._last_event = ev
                self._live.console.print(f"t={status.sim_time_s:.1f}s {ev}", highlight=False)

    def _say(self, line: str) -> None:
        print(line, file=self.plain_stream, flush=True)

    def _plain_update(self, st: ExplorerStatus) -> None:
        # Each pass has its own explorer and status: the same event of another pass is new.
        key = (id(st), st.last_event)
        if key == self._last_key:
            return
        self._last_key = key
        ev = st.last_event
        done, total = progress(st)
        if self.verbose and is_detail(ev):
            self._say(f"[{done}/{total}] t={st.sim_time_s:.1f}s {ev}")
        if ev == "pass done":
            self._passes_done += 1
            self._contacts_before += st.contacts
            self._time_before_s += st.sim_time_s
            counts_now = counts_text(st.map.counts_by_name())
            if counts_now == self._last_pass_counts:
                # A pass that classified nothing gets no line of its own (log.txt has it).
                self._idle_passes += 1
            else:
                idle = self._idle_passes
                note = f" (and {idle} that classified nothing)" if idle else ""
                self._last_pass_counts = counts_now
                self._idle_passes = 0
                self._say(
                    f"[{done}/{total}] pass {self._passes_done} done{note}: "
                    f"{counts_now}; {st.contacts} contacts, {st.sim_time_s:.1f} s"
                )
        elif ev == "done":
            self._say(
                f"[{done}/{total}] done after {self._passes_done} pass(es): "
                f"{counts_text(st.map.counts_by_name())}; {self._contacts_before} contacts, "
                f"{self._time_before_s:.1f} s"
            )
        # One line per finished layer.
        for d in range(st.grid.shape[2]):
            if d in self._done_layers:
                continue
            if all(not st.map.is_unknown(i) for i in st.map.layer(d)):
                self._done_layers.add(d)
                counts: dict[str, int] = {}
                for i in st.map.layer(d):
                    counts[st.map.state(i).value] = counts.get(st.map.state(i).value, 0) + 1
                self._say(f"[{done}/{total}] layer {d} done: {counts_text(counts)}")

    def _render(self) -> Panel:
        st = self._status
        if st is None:
            return Panel("starting…", title="hapex explore")
        done, total = progress(st)
        d = st.current[2] if st.current is not None else 0
        if st.target is not None and st.phase == "probe":
            d = st.target[2]
        elapsed = time.monotonic() - self._t0
        eta = (elapsed / done * (total - done)) if done else 0.0
        info = Table.grid(padding=(0, 2))
        fx, fy, fz = st.force_n
        info.add_row("layer", f"{d + 1}/{st.grid.shape[2]}", "phase", st.phase)
        info.add_row(
            "force",
            f"lat {(fx * fx + fy * fy) ** 0.5:4.2f} N  ax {abs(fz):4.2f} N",
            "contacts",
            str(st.contacts),
        )
        info.add_row("sim time", f"{st.sim_time_s:7.1f} s", "ETA", f"{eta:5.0f} s wall")
        bar = ProgressBar(total=total, completed=done, width=40)
        legend = Text(
            "◉ stick  ◎ target  □ free  ■ occupied  × out of reach  ▒ blocked  · unknown",
            style="dim",
        )
        return Panel(
            Group(
                render_layer(st, d),
                info,
                Text(f"{done}/{total} cells"),
                bar,
                Text(st.last_event, style="italic"),
                legend,
            ),
            title="hapex explore",
        )
