"""The live view of an exploration: the current layer, the stick, the force, progress and ETA.

On a terminal it is a rich ``Live`` display refreshed a few times a second from its own timer,
reading a snapshot of the explorer's status (the run never waits for the screen). Elsewhere it
prints one plain line per event worth a line (a layer finished, a contact, a refusal).
"""

from __future__ import annotations

import sys
import time
from typing import IO

from rich.console import Console, Group
from rich.live import Live
from rich.panel import Panel
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from hapex.core.grid import CellState
from hapex.runtime.explorer import ExplorerStatus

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
    ) -> None:
        self.console = console or Console(stderr=True)
        self.plain = not self.console.is_terminal
        self.quiet = self.console.quiet
        self._said_deferred: set[str] = set()
        self.plain_stream = plain_stream or sys.stderr
        self.refresh_hz = refresh_hz
        self._status: ExplorerStatus | None = None
        self._live: Live | None = None
        self._t0 = time.monotonic()
        self._last_event = ""
        self._done_layers: set[int] = set()

    def __enter__(self) -> LiveView:
        if not self.plain and not self.quiet:
            self._live = Live(
                get_renderable=self._render,
                console=self.console,
                refresh_per_second=self.refresh_hz,
                transient=False,
            )
            self._live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.__exit__(None, None, None)

    def update(self, status: ExplorerStatus) -> None:
        self._status = status
        if self.plain and not self.quiet:
            self._plain_update(status)

    def _plain_update(self, st: ExplorerStatus) -> None:
        ev = st.last_event
        if ev == self._last_event:
            return
        self._last_event = ev
        done, total = progress(st)
        if "deferred" in ev:
            cell = ev.split(" deferred", 1)[0]
            if cell in self._said_deferred:
                return
            self._said_deferred.add(cell)
        if "contact" in ev or "deferred" in ev or ev in ("done", "pass done"):
            print(
                f"[{done}/{total}] t={st.sim_time_s:.1f}s {ev}", file=self.plain_stream, flush=True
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
                summary = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
                print(
                    f"[{done}/{total}] layer {d} done: {summary}",
                    file=self.plain_stream,
                    flush=True,
                )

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
