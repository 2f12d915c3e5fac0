"""The serial transport end to end through the pseudo-terminal DAQ emulator."""

from __future__ import annotations

import asyncio
import errno
import os

import pytest
import serial

from drivers.errors import (
    DeviceBusy,
    DeviceLost,
    DeviceNotFound,
    DevicePermissionError,
    ProtocolError,
    StaleStream,
)
from drivers.optoforce.daq_model import DaqConfig, DaqModel
from drivers.optoforce.emulator import Corruption, PtyEmulator, emulator_from_url
from drivers.optoforce.protocol import Filter, Speed, Zero, config_frame, serial_number_request
from drivers.optoforce.scaling import OMD_20_SE_40N_NOMINAL
from drivers.optoforce.serial_transport import SerialForceSensor, open_serial_port
from drivers.optoforce.status import Fault, Status


def run(coro, timeout_s: float = 10.0):
    async def guarded():
        return await asyncio.wait_for(coro, timeout_s)

    return asyncio.run(guarded())


def wait_until(cond, timeout_s: float = 2.0) -> bool:
    """Poll a condition set by the emulator's thread (it reads the host's bytes on its own)."""
    import time

    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


async def take(sensor, n: int):
    out = []
    async for s in sensor.samples():
        out.append(s)
        if len(out) >= n:
            break
    return out


@pytest.fixture
def emu():
    e = PtyEmulator(DaqModel(serial="ISE0A129"))
    e.start()
    yield e
    e.stop()


def test_samples_are_what_the_emulator_sent(emu):
    async def main():
        sensor = SerialForceSensor(emu.port, speed=Speed.HZ_1000, filter=Filter.HZ_50)
        await sensor.open()
        got = await take(sensor, 40)
        await sensor.close()
        return sensor, got

    sensor, got = run(main())
    assert sensor.serial_number == "ISE0A129"
    # The host configured 1000 Hz / 50 Hz and asked for the serial number, in that order.
    assert bytes(emu.host_bytes).startswith(
        config_frame(Speed.HZ_1000, Filter.HZ_50, Zero.REMOVE) + serial_number_request()
    )
    # ...and stopped the stream on close.
    stop = config_frame(Speed.STOP, Filter.HZ_50)
    assert wait_until(lambda: bytes(emu.host_bytes).endswith(stop))
    sent = {f.counter: f.counts for f in emu.sent}
    counters = [s.counter for s in got]
    assert counters == list(range(counters[0], counters[0] + 40))
    for s in got:
        assert s.raw_counts == sent[s.counter]
        assert (s.fx_n, s.fy_n, s.fz_n) == OMD_20_SE_40N_NOMINAL.to_newtons(s.raw_counts)
    assert sensor.stats.frames_rejected == 0 and sensor.stats.gaps == 0


def test_corrupted_frames_are_rejected_counted_and_show_as_a_gap(emu):
    async def main():
        sensor = SerialForceSensor(emu.port, speed=Speed.HZ_1000)
        await sensor.open()
        await take(sensor, 5)
        emu.corrupt_next(Corruption.FLIP, Corruption.DROP, Corruption.INSERT)
        got = await take(sensor, 30)
        await sensor.close()
        return sensor, got

    sensor, got = run(main())
    damaged = [f.counter for f in emu.sent if f.corrupted]
    assert len(damaged) == 3
    counters = {s.counter for s in got}
    assert not counters & set(damaged)
    sent = {f.counter: f.counts for f in emu.sent}
    assert all(s.raw_counts == sent[s.counter] for s in got)
    st = sensor.stats
    assert st.frames_rejected + st.headers_rejected >= 1 and st.bytes_rejected >= 15
    assert st.gaps == 1 and st.frames_missing == 3


def test_status_faults_reach_the_samples_named(emu):
    async def main():
        sensor = SerialForceSensor(emu.port, speed=Speed.HZ_1000)
        await sensor.open()
        emu.model.set_faults(Fault.OVERLOAD_FZ | Fault.SENSOR_TEMPERATURE)
        async for s in sensor.samples():
            if s.status:
                break
        await sensor.close()
        return s

    s = run(main())
    assert Status.decode(s.status).names() == ["sensor temperature error", "overload Fz"]


def test_retare_runs_the_edge_sequence_and_drops_old_frames(emu):
    async def main():
        sensor = SerialForceSensor(emu.port, speed=Speed.HZ_1000)
        await sensor.open()
        await take(sensor, 3)
        await sensor.retare()
        got = await take(sensor, 10)
        tare = emu.model.tare_counts  # (closing sends zero = 0, which removes it)
        await sensor.close()
        return got, tare

    got, tare = run(main())
    assert tare is not None
    tared = [tuple(r - t for r, t in zip(emu.model.raw_counts(s.counter), tare)) for s in got]
    assert [s.raw_counts for s in got] == tared
    host = bytes(emu.host_bytes)
    remove = config_frame(Speed.HZ_1000, Filter.HZ_15, Zero.REMOVE)
    tare = config_frame(Speed.HZ_1000, Filter.HZ_15, Zero.TARE)
    assert host.find(tare) > host.rfind(remove, 0, host.find(tare)) > 0


def test_device_vanishing_mid_stream_is_device_lost_not_a_hang(emu):
    async def main():
        sensor = SerialForceSensor(emu.port, speed=Speed.HZ_1000)
        await sensor.open()
        await take(sensor, 5)
        emu.vanish()
        with pytest.raises(DeviceLost, match="device lost"):
            async for _ in sensor.samples():
                pass
        await sensor.close()

    run(main(), timeout_s=5.0)


def test_stream_that_stops_raises_stale_within_a_few_periods(emu):
    async def main():
        sensor = SerialForceSensor(emu.port, speed=Speed.HZ_100, stale_after_periods=5)
        await sensor.open()
        await take(sensor, 2)
        emu.model.config = DaqConfig(Speed.STOP, Filter.HZ_15, Zero.REMOVE)  # DAQ goes silent
        with pytest.raises(StaleStream):
            async for _ in sensor.samples():
                pass
        await sensor.close()

    run(main(), timeout_s=5.0)


def test_no_acknowledge_is_a_protocol_error():
    master, slave = os.openpty()  # a serial port with nothing that speaks OptoForce behind it
    try:

        async def main():
            sensor = SerialForceSensor(os.ttyname(slave), ack_timeout_s=0.2)
            await sensor.open()

        with pytest.raises(ProtocolError, match="no configuration acknowledge"):
            run(main())
    finally:
        os.close(master)
        os.close(slave)


def test_missing_port_is_device_not_found():
    with pytest.raises(DeviceNotFound, match="/dev/ttyNOPE0"):
        open_serial_port("/dev/ttyNOPE0")


def test_second_opener_is_told_the_port_is_busy(emu):
    first = open_serial_port(emu.port)
    try:
        with pytest.raises(DeviceBusy, match="in use"):
            open_serial_port(emu.port)
    finally:
        first.close()


def test_permission_denied_names_the_dialout_group(monkeypatch):
    # Tests run as root here, so the kernel's EACCES is reproduced at pyserial's boundary.
    def refuse(self):
        raise serial.SerialException(errno.EACCES, "could not open port: Permission denied")

    monkeypatch.setattr(serial.Serial, "open", refuse)
    with pytest.raises(DevicePermissionError, match="dialout"):
        open_serial_port("/dev/ttyACM0")


def test_sim_url_runs_the_emulator_behind_the_real_serial_path():
    async def main():
        sensor = SerialForceSensor("sim://optoforce?serial=ABCD1234", speed=Speed.HZ_1000)
        await sensor.open()
        emu = sensor.emulator
        got = await take(sensor, 10)
        await sensor.close()
        return sensor, emu, got

    sensor, emu, got = run(main())
    assert sensor.serial_number == "ABCD1234" and emu is not None and emu.port.startswith("/dev/")
    assert sensor.emulator is None  # stopped with the sensor
    sent = {f.counter: f.counts for f in emu.sent}
    assert all(s.raw_counts == sent[s.counter] for s in got)


@pytest.mark.parametrize(
    "url", ["sim://optoforce?bogus=1", "sim://x?corrupt=2", "sim://x?serial=SHORT"]
)
def test_bad_sim_urls_are_refused(url):
    with pytest.raises(ValueError):
        emulator_from_url(url)


def test_counter_stepping_by_the_speed_divisor_is_not_a_gap():
    emu = PtyEmulator(DaqModel(counter_step_is_divisor=True))
    emu.start()
    try:

        async def main():
            sensor = SerialForceSensor(emu.port, speed=Speed.HZ_333)
            await sensor.open()
            got = await take(sensor, 12)
            await sensor.close()
            return sensor, got

        sensor, got = run(main())
    finally:
        emu.stop()
    steps = {(b.counter - a.counter) % 65536 for a, b in zip(got, got[1:])}
    assert steps == {3}
    assert sensor.stats.counter.step == 3 and sensor.stats.gaps == 0


def test_emulator_command_line_serves_a_pty_the_driver_can_open():
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "drivers.optoforce.emulator", "--serial", "CLI00001"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/")

        async def main():
            sensor = SerialForceSensor(port, speed=Speed.HZ_1000)
            await sensor.open()
            got = await take(sensor, 5)
            await sensor.close()
            return sensor.serial_number, got

        serial_number, got = run(main())
        assert serial_number == "CLI00001" and len(got) == 5
        model = DaqModel()
        assert all(s.raw_counts == model.expected_counts(s.counter) for s in got)
    finally:
        proc.terminate()
        proc.wait(timeout=5)


def test_a_daq_that_does_not_report_its_serial_still_streams():
    emu = PtyEmulator(DaqModel(answers_serial_request=False))
    emu.start()
    try:

        async def main(require: bool):
            sensor = SerialForceSensor(
                emu.port, speed=Speed.HZ_1000, ack_timeout_s=0.2, require_serial_number=require
            )
            await sensor.open()
            got = await take(sensor, 3)
            await sensor.close()
            return sensor.serial_number, got

        serial_number, got = run(main(False))
        assert serial_number is None and len(got) == 3
        with pytest.raises(ProtocolError, match="serial number"):
            run(main(True))
    finally:
        emu.stop()
