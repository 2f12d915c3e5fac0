"""The CAN transport through python-can's virtual bus, against the CAN DAQ emulator."""

from __future__ import annotations

import asyncio
import uuid

import can
import pytest

from drivers.errors import DeviceLost, DeviceNotFound
from drivers.optoforce.can_emulator import CanDaqEmulator
from drivers.optoforce.can_transport import CanForceSensor, split_for_can
from drivers.optoforce.daq_model import DaqModel
from drivers.optoforce.ports import sensor_for_port
from drivers.optoforce.protocol import Filter, Speed, Zero, config_frame, serial_number_request


def run(coro, timeout_s: float = 10.0):
    async def guarded():
        return await asyncio.wait_for(coro, timeout_s)

    return asyncio.run(guarded())


async def take(sensor, n):
    out = []
    async for s in sensor.samples():
        out.append(s)
        if len(out) >= n:
            break
    return out


def channel() -> str:
    return f"opto-{uuid.uuid4().hex[:8]}"


def test_config_goes_out_as_an_8_and_a_1_byte_frame():
    assert [len(c) for c in split_for_can(config_frame(Speed.HZ_100))] == [8, 1]


@pytest.mark.parametrize("ids", [(0x100, 0x101), (0x210, 0x211)])
def test_samples_over_virtual_can_are_what_the_daq_sent(ids):
    data_id, config_id = ids
    ch = channel()
    sniffer = can.Bus(interface="virtual", channel=ch)
    model = DaqModel(serial="CAN00042")
    emu = CanDaqEmulator(ch, model=model, data_id=data_id, config_id=config_id)
    emu.start()
    try:

        async def main():
            sensor = CanForceSensor(
                channel=ch,
                interface="virtual",
                data_id=data_id,
                config_id=config_id,
                speed=Speed.HZ_1000,
                filter=Filter.HZ_150,
            )
            await sensor.open()
            got = await take(sensor, 30)
            await sensor.close()
            return sensor, got

        sensor, got = run(main())
    finally:
        emu.stop()
    assert sensor.serial_number == "CAN00042"
    counters = [s.counter for s in got]
    assert counters == list(range(counters[0], counters[0] + 30))
    assert all(s.raw_counts == emu.model.expected_counts(s.counter) for s in got)
    assert set(counters) <= set(emu.sent_counters)
    # What the host put on the bus: config 8 + 1 bytes, then the serial request, on config_id.
    host = []
    while (m := sniffer.recv(timeout=0)) is not None:
        if m.arbitration_id == config_id:
            host.append(bytes(m.data))
    sniffer.shutdown()
    cfg = config_frame(Speed.HZ_1000, Filter.HZ_150, Zero.REMOVE)
    assert host[:3] == [cfg[:8], cfg[8:], serial_number_request()]


def test_data_split_at_any_boundary_decodes_the_same():
    # CAN frames need not align with DAQ frames: feed a stream re-split at 3-byte pieces.
    ch = channel()
    tx = can.Bus(interface="virtual", channel=ch)
    model = DaqModel()
    frames = b"".join(model.next_frame() for _ in range(10))

    async def main():
        sensor = CanForceSensor(channel=ch, interface="virtual", ack_timeout_s=0.2)
        sensor._wakeup = asyncio.Event()
        await sensor._open_link()
        sensor._is_open = True
        for i in range(0, len(frames), 3):
            tx.send(can.Message(arbitration_id=0x100, data=frames[i : i + 3], is_extended_id=False))
            tx.send(can.Message(arbitration_id=0x555, data=b"\xaa\x07\x08", is_extended_id=False))
        got = await take(sensor, 10)
        await sensor._close_link()
        return got

    got = run(main())
    tx.shutdown()
    assert [s.counter for s in got] == list(range(10))  # other ids ignored


def test_bus_failure_mid_stream_is_device_lost():
    ch = channel()
    emu = CanDaqEmulator(ch)
    emu.start()
    try:

        async def main():
            # A long stale deadline, so the loss (seen within one 50 ms recv) is what ends it.
            sensor = CanForceSensor(
                channel=ch, interface="virtual", speed=Speed.HZ_1000, stale_floor_s=2.0
            )
            await sensor.open()
            await take(sensor, 3)
            sensor._bus.shutdown()  # the adapter goes away under the notifier
            with pytest.raises(DeviceLost):
                async for _ in sensor.samples():
                    pass
            sensor._bus = None
            await sensor.close()

        run(main(), timeout_s=5.0)
    finally:
        emu.stop()


def test_unknown_can_interface_is_device_not_found():
    async def main():
        await sensor_for_port("can://no-such-interface/x").open()

    with pytest.raises(DeviceNotFound):
        run(main())


def test_can_port_url_parses_ids():
    s = sensor_for_port("can://virtual/abc?data_id=0x200&config_id=0x201")
    assert isinstance(s, CanForceSensor)
    assert (s.interface, s.channel, s.data_id, s.config_id) == ("virtual", "abc", 0x200, 0x201)
    with pytest.raises(DeviceNotFound):
        sensor_for_port("can://virtual")
