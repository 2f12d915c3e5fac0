"""``run.rrd`` as the run goes: a background thread turns what the rig already keeps into Rerun.

The control loop does nothing for the recording. The rig keeps every force sample (and the
compensated force the contact monitor used), the executor every control step (joints, tip,
reference), the latch every stop and the monitor every contact; the explorer's journal hands
each classified cell to :meth:`RunRecorder.cell` (one list append). The recorder's own thread
reads the new part of those lists and logs it:

- on the simulated clock (time waits for computation) it drains every ``poll_s``;
- on the real clock it works only while the control loop is idle (no new control step for
  ``idle_s``: between moves, the arm at rest), in bounded chunks, checking again between
  chunks, so it never holds the interpreter while a control step is due.

:meth:`close` (after the run, the arm at rest) drains the rest and closes the file. The lists
only grow, so reading ``lst[a:b]`` from another thread is safe.
"""

from __future__ import annotations

import os
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hapex.core.control import StopReason
from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.link_poses import LinkPoses
from hapex.core.map import Classification, ExplorationMap, MapChange
from hapex.runtime.clock import SimClock
from hapex.runtime.realtime import helper_policy
from hapex.runtime.rig import Rig

RRD_FILE = "run.rrd"

_WARN = frozenset({StopReason.CONTACT, StopReason.COLLISION_PREDICTED, StopReason.SINGULARITY})


@dataclass(frozen=True)
class RecorderSettings:
    realtime: bool = False
    poll_s: float = 2.0  # simulated clock: drain this often (wall time)
    idle_poll_s: float = 0.02  # real clock: look this often whether the loop is idle
    idle_s: float = 0.06  # real clock: no control step for this long = the loop is idle
    chunk_steps: int = 50  # real clock: control steps per chunk
    chunk_samples: int = 400  # real clock: force samples per chunk
    pose_every: int = 2  # the arm's pose every this many control steps (joints: every step)
    unknown_every: int = 20  # the unknown cells' boxes every this many classifications


class RunRecorder:
    """Owns the Rerun writer and its thread. ``start()``, ``cell()`` as cells are classified,
    ``close()`` at the end (also on failure: what was recorded stays readable)."""

    def __init__(
        self,
        path: Path,
        rig: Rig,
        grid: GridSpec | None,
        name: str,
        settings: RecorderSettings = RecorderSettings(),
        truth_boxes: Sequence[tuple[Sequence[float], Sequence[float]]] = (),
        run_id: str = "",
    ) -> None:
        """``run_id`` (the run folder) names the recording: the recordings of one run (a
        resumed run writes another file) share their Rerun recording id."""
        from hapex.runtime.recording.writer import RrdWriter

        self.path = Path(path)
        self.rig = rig
        self.grid = grid
        self.settings = settings
        self.links = LinkPoses(rig.model.urdf_xml)
        rid = (
            str(uuid.uuid5(uuid.NAMESPACE_URL, "hapex:" + str(Path(run_id).resolve())))
            if run_id
            else None
        )
        self.writer = RrdWriter(self.path, name, recording_id=rid)
        c = rig.profile.contact
        g0 = g1 = None
        if grid is not None:
            g0 = np.asarray(grid.origin_m, dtype=float)
            g1 = g0 + np.asarray(grid.shape, dtype=float) * grid.cell_size_m
        self.writer.scene(
            (*self.links.shapes, *self.links.fixed_shapes),
            self.links.fixed_poses,
            rig.profile.body.min_m,
            rig.profile.body.max_m,
            None if g0 is None else g0.tolist(),
            None if g1 is None else g1.tolist(),
            truth_boxes,
            (c.lateral_threshold_n, c.axial_threshold_n),
        )
        self._cells_in: list[tuple[float, Classification]] = []
        self._states: dict[Index, CellState] = {}
        self._n_samples = self._n_steps = self._n_stops = self._n_contacts = self._n_cells = 0
        self._contact_points: list[np.ndarray] = []
        self._changes = self._unknown_logged = 0
        self._last_tip: np.ndarray | None = None
        self._lock = threading.Lock()  # one drain at a time (thread, close)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.rows: dict[str, int] = {"forces": 0, "steps": 0, "cells": 0, "stops": 0}

    # -- feeding (called from the run's thread; O(1)) -------------------------------------
    def cell(self, change: Classification) -> None:
        self._cells_in.append((self.rig.clock.now_s(), change))

    # -- thread ---------------------------------------------------------------------------
    def start(self, initial: ExplorationMap | None = None) -> RunRecorder:
        """Log the cells as they are now (all unknown, or a resumed map's) and start."""
        if self.grid is not None:
            self._states = {
                i: (initial.state(i) if initial is not None else CellState.UNKNOWN)
                for i in self.grid.indices()
            }
            t0 = self.rig.clock.now_s()
            for state in CellState:
                self._log_state(t0, state, {i for i, s in self._states.items() if s is state})
        self._thread = threading.Thread(target=self._run, name="hapex-recorder", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        s = self.settings
        # Below the loop's priority, never at it (hapex.runtime.realtime.helper_policy).
        helper_policy(getattr(self.rig.clock, "scheduling", None))
        try:
            if not s.realtime:
                while not self._stop.wait(s.poll_s):
                    self.drain()
                return
            seen, since = -1, time.monotonic()
            while not self._stop.wait(s.idle_poll_s):
                n = len(self.rig.executor.trajectory)
                now = time.monotonic()
                if n != seen:
                    seen, since = n, now
                    continue
                if now - since >= s.idle_s:
                    self.drain(max_steps=s.chunk_steps, max_samples=s.chunk_samples)
        except BaseException as e:  # noqa: BLE001 - a recording failure must not stop the run
            self.error = e

    def close(self) -> None:
        """Stop the thread, record everything left, close the file."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        try:
            self.drain()
            if self.grid is not None and self._cells_in and self._unknown_logged < self._changes:
                unknown = {i for i, st in self._states.items() if st is CellState.UNKNOWN}
                self._log_state(self._cells_in[-1][0], CellState.UNKNOWN, unknown)
        except Exception as e:  # noqa: BLE001 - said in the summary; the run's files come first
            self.error = self.error or e
        finally:
            self.writer.close()

    # -- draining -------------------------------------------------------------------------
    def drain(self, max_steps: int | None = None, max_samples: int | None = None) -> None:
        with self._lock:
            self._drain_steps(max_steps)
            self._drain_forces(max_samples)
            self._drain_cells()
            self._drain_stops()

    def _drain_forces(self, limit: int | None) -> None:
        rig = self.rig
        a = self._n_samples
        b = min(len(rig.samples), len(rig.compensated_n))
        if limit is not None:
            b = min(b, a + limit)
        if b <= a:
            return
        new = rig.samples[a:b]
        comp = np.asarray(rig.compensated_n[a:b], dtype=float)
        t = np.fromiter((s.t_s for s in new), float, len(new))
        raw = np.array([(s.fx_n, s.fy_n, s.fz_n) for s in new], dtype=float)
        self.writer.forces(t, raw, comp)
        self._n_samples = b
        self.rows["forces"] += b - a

    def _drain_steps(self, limit: int | None) -> None:
        traj = self.rig.executor.trajectory
        a = self._n_steps
        b = len(traj) if limit is None else min(len(traj), a + limit)
        if b <= a:
            return
        pts = traj[a:b]
        t = np.fromiter((p.t_s for p in pts), float, len(pts))
        q = np.array([p.q_rad for p in pts], dtype=float)
        tip = np.array([p.tip_m for p in pts], dtype=float)
        ref = np.array([p.ref_m for p in pts], dtype=float)
        # The arm's pose and the tip at every other control step (25 Hz: smooth to the eye,
        # half the file); the joints at every step.
        rows = np.array([i for i in range(b - a) if (a + i) % self.settings.pose_every == 0])
        rows = rows.astype(int)
        trans, quats = self.links.poses(q[rows]) if len(rows) else (np.empty(0), np.empty(0))
        self.writer.trajectory(t, q, tip, ref, rows, self.links.links, trans, quats)
        self._last_tip = tip[-1]
        self._n_steps = b
        self.rows["steps"] += b - a

    def _drain_cells(self) -> None:
        if self.grid is None:
            return
        a, b = self._n_cells, len(self._cells_in)
        if b <= a:
            return
        # Cells classified at one instant are logged together.
        batch: list[tuple[float, Classification]] = []
        for item in self._cells_in[a:b]:
            if batch and item[0] != batch[-1][0]:
                self._log_cells(batch)
                batch = []
            batch.append(item)
        if batch:
            self._log_cells(batch)
        self._n_cells = b
        self.rows["cells"] += b - a

    def _log_cells(self, batch: list[tuple[float, Classification]]) -> None:
        t = batch[0][0]
        touched: set[CellState] = set()
        for _t, ch in batch:
            old = self._states.get(ch.index, CellState.UNKNOWN)
            self._states[ch.index] = ch.state
            touched |= {old, ch.state}
        self._changes += len(batch)
        if CellState.UNKNOWN in touched:
            # The shrinking set of unknown cells is the bulk of the boxes: less often.
            if self._changes - self._unknown_logged < self.settings.unknown_every:
                touched.discard(CellState.UNKNOWN)
            else:
                self._unknown_logged = self._changes
        for state in touched:
            self._log_state(t, state, {i for i, s in self._states.items() if s is state})

    def _log_state(self, t_s: float, state: CellState, cells: set[Index]) -> None:
        assert self.grid is not None
        g = self.grid
        centers = np.array([g.center_m(i) for i in sorted(cells)], dtype=float).reshape(-1, 3)
        self.writer.cells(t_s, state, centers, g.cell_size_m / 2)

    def _drain_stops(self) -> None:
        rig = self.rig
        hist = rig.latch.history
        end = len(hist)  # read once: the run's thread may append a stop while this drains
        for ev in hist[self._n_stops : end]:
            level = "WARN" if ev.reason in _WARN else "ERROR"
            text = ev.reason.value + (f": {ev.detail}" if ev.detail else "")
            self.writer.event(ev.t_s, "events/stops", text, level)
            self.rows["stops"] += 1
        self._n_stops = end
        events = rig.monitor.events
        new = events[self._n_contacts : len(events)]
        for c in new:
            tip = c.tip_m if c.tip_m is not None else self._last_tip
            text = f"contact: lateral {c.lateral_n:.2f} N, axial {c.axial_n:.2f} N"
            self.writer.event(c.t_s, "events/contacts", text, "WARN")
            if tip is not None:
                self._contact_points.append(np.asarray(tip, dtype=float))
                self.writer.contacts(c.t_s, np.array(self._contact_points))
        self._n_contacts += len(new)


@contextmanager
def _normal_scheduling_here() -> Iterator[None]:
    """Run the block under SCHED_OTHER on this thread, then restore its policy. A thread
    inherits the policy of the thread that starts it: Rerun starts its own native threads
    (batcher, file writer, tokio workers, allocator) when its recording stream is made and
    first logged to. Made from the control loop's SCHED_FIFO thread they shared its priority,
    and a FIFO thread is not preempted by one of equal priority: a busy writer held a core
    from the loop (a real-clock explore stopped on three steps 88-90 ms late)."""
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    except (AttributeError, OSError):
        yield
        return
    if policy == os.SCHED_OTHER:
        yield
        return
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pass
    try:
        yield
    finally:
        try:
            os.sched_setscheduler(0, policy, param)
        except OSError:
            pass


def start_recorder(
    folder: Path,
    rig: Rig,
    grid: GridSpec | None,
    name: str,
    log: Callable[[str], None],
    resume: bool = False,
    initial: ExplorationMap | None = None,
) -> RunRecorder | None:
    """Start recording a run into ``folder``: ``run.rrd``, or ``run-resume-N.rrd`` when
    resuming (same recording id, so the viewer shows them as one run). The simulated world's
    boxes go in as ground truth. None (said in the run's log) if it cannot record: the run
    goes on without it."""
    folder = Path(folder)
    file = RRD_FILE
    if resume and (folder / RRD_FILE).exists():
        k = 1
        while (folder / f"run-resume-{k}.rrd").exists():
            k += 1
        file = f"run-resume-{k}.rrd"
    truth = [(b.min_m, b.max_m) for b in rig.sim.world.boxes] if rig.sim is not None else []
    settings = RecorderSettings(realtime=not isinstance(rig.clock, SimClock))
    try:
        with _normal_scheduling_here():
            rec = RunRecorder(folder / file, rig, grid, name, settings, truth, run_id=str(folder))
            return rec.start(initial=initial)
    except Exception as e:  # noqa: BLE001 - the run goes on without a recording
        log(f"no recording: {type(e).__name__}: {e}")
        return None


class RecorderSlot:
    """A recorder started later (``open()``: once the run's signal handling is in place, since
    starting one takes a moment), fed and closed through here whether or not it started."""

    def __init__(self, make: Callable[[], RunRecorder | None] | None) -> None:
        self._make = make
        self.recorder: RunRecorder | None = None

    def open(self) -> None:
        if self._make is not None and self.recorder is None:
            self.recorder = self._make()

    def cell(self, change: MapChange) -> None:
        # The recording logs cell states; contact candidates are the journal's and the map's.
        if self.recorder is not None and isinstance(change, Classification):
            self.recorder.cell(change)

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()


def summary_of(recorder: RunRecorder | None) -> dict[str, Any]:
    """What the recording holds, for the run's summary."""
    if recorder is None:
        return {"recording": None}
    return {
        "recording": str(recorder.path),
        "recording_rows": dict(recorder.rows),
        "recording_error": None if recorder.error is None else str(recorder.error),
    }
