"""An OptoForce CAN DAQ on a python-can bus (e.g. ``interface="virtual"``) for tests and demos.

Listens on the config id, reassembles the host's bytes into the DAQ model, answers on the data
id, and streams data frames split over 8-byte CAN frames at the configured rate (wall clock,
own thread).
"""

from __future__ import annotations

import threading
import time

import can

from drivers.optoforce.can_transport import DEFAULT_CONFIG_ID, DEFAULT_DATA_ID, split_for_can
from drivers.optoforce.daq_model import DaqModel


class CanDaqEmulator:
    def __init__(
        self,
        channel: str,
        interface: str = "virtual",
        model: DaqModel | None = None,
        data_id: int = DEFAULT_DATA_ID,
        config_id: int = DEFAULT_CONFIG_ID,
    ) -> None:
        self.model = model or DaqModel()
        self.data_id = data_id
        self.config_id = config_id
        self._bus = can.Bus(interface=interface, channel=channel)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.sent_counters: list[int] = []

    def start(self) -> None:
        self._thread = threading.Thread(target=self._serve, name="optoforce-can-emu", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._bus.shutdown()

    def __enter__(self) -> CanDaqEmulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _send(self, data: bytes) -> None:
        for chunk in split_for_can(data):
            msg = can.Message(arbitration_id=self.data_id, data=chunk, is_extended_id=False)
            self._bus.send(msg)

    def _serve(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            timeout = max(0.0, min(0.02, next_t - time.monotonic()))
            msg = self._bus.recv(timeout=timeout)
            if msg is not None and msg.arbitration_id == self.config_id:
                was_streaming = self.model.streaming
                for reply in self.model.handle_host(bytes(msg.data)):
                    self._send(reply)
                if self.model.streaming and not was_streaming:
                    next_t = time.monotonic()
            now = time.monotonic()
            if self.model.streaming and now >= next_t:
                self.sent_counters.append(self.model.counter)
                self._send(self.model.next_frame())
                next_t += self.model.period_s
                if next_t < now - 0.1:
                    next_t = now + self.model.period_s
