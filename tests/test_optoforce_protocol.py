"""The OptoForce frame decoder against real DAQ recordings, and the host-side builders."""

from __future__ import annotations

import hashlib
import random
from pathlib import Path

import pytest

from drivers.optoforce.counter import CounterTracker
from drivers.optoforce.protocol import (
    ConfigAck,
    DataFrame,
    DropBuffered,
    Filter,
    FrameDecoder,
    FrameKind,
    Send,
    SerialNumberReply,
    Speed,
    UndocumentedFrame,
    Wait,
    Zero,
    config_frame,
    encode_config_ack,
    encode_data_frame,
    encode_serial_reply,
    retare_sequence,
    serial_number_request,
)
from drivers.optoforce.scaling import (
    OMD_20_SE_40N_NOMINAL,
    SensitivityReportError,
    load_report,
    parse_report,
)
from drivers.optoforce.status import Fault, Status, encode_status

DATA = Path(__file__).parent / "data" / "optoforce"
ROOT = Path(__file__).resolve().parents[1]


def recording(name: str) -> bytes:
    return (DATA / name).read_bytes()


def decode_in_chunks(data: bytes, chunk: int) -> tuple[list, FrameDecoder]:
    d = FrameDecoder()
    out = []
    for i in range(0, len(data), chunk):
        out += d.feed(data[i : i + chunk])
    return out, d


# --------------------------------------------------------------------- omd45 recording


@pytest.fixture(scope="module")
def omd45():
    data = recording("omd45-usb-capture.bin")
    frames, dec = decode_in_chunks(data, 10000)  # the recorder's read size
    return data, frames, dec


def test_omd45_recording_is_the_documented_file(omd45):
    data, _, _ = omd45
    assert len(data) == 550_000
    assert hashlib.sha256(data).hexdigest() == (
        "6d45490f4b8ebc2132052bc3c004f7669ad22705fb356dc1ee7a72dc185a1aac"
    )


def test_omd45_starts_with_the_config_acknowledge(omd45):
    data, frames, _ = omd45
    assert data[:7] == bytes((170, 0, 80, 1, 0, 0, 251))
    assert frames[0] == ConfigAck(0) and frames[0].ok


def test_omd45_has_34374_consecutive_valid_data_frames(omd45):
    _, frames, dec = omd45
    data_frames = frames[1:]
    assert len(frames) == 1 + 34_374
    assert all(isinstance(f, DataFrame) and f.kind is FrameKind.DATA_1CH_3AXIS for f in data_frames)
    assert [f.counter for f in data_frames] == list(range(11626, 46000))
    assert {f.status for f in data_frames} == {0}
    st = dec.stats
    assert st.frames_rejected == 0 and st.bytes_rejected == 0 and st.headers_rejected == 0
    assert st.gaps == 0 and st.frames_missing == 0 and st.counter.step == 1


def test_omd45_first_frame_and_count_ranges(omd45):
    _, frames, _ = omd45
    first = frames[1]
    assert (first.counter, first.status, first.forces_counts) == (11626, 0, (-9, -5, 7))
    axes = list(zip(*(f.forces_counts for f in frames[1:])))
    assert (min(axes[0]), max(axes[0])) == (-1692, 1906)
    assert (min(axes[1]), max(axes[1])) == (-2677, 1927)
    assert (min(axes[2]), max(axes[2])) == (-3316, 24)


def test_omd45_trailing_partial_frame_is_held_not_reported(omd45):
    data, _, dec = omd45
    assert dec.pending_bytes == 9
    assert data[-9] == 170
    assert dec.stats.bytes_in == 550_000


def test_omd45_decodes_identically_byte_by_byte_and_in_odd_chunks(omd45):
    data, frames, _ = omd45
    part = data[: 16 * 500 + 7 + 5]
    expected = [f for f in frames[: 1 + 500]]
    for chunk in (1, 3, 17, 4096):
        got, _ = decode_in_chunks(part, chunk)
        assert got == expected


def test_omd45_newtons_from_its_own_sensitivity_report(omd45):
    _, frames, _ = omd45
    report = load_report(ROOT / "calibration" / "OMD-45-FH-2000N.toml")
    fx, fy, fz = report.to_newtons((-1692, -2677, -3316))
    assert fx == pytest.approx(-1692 / (7925 / 300))
    assert fy == pytest.approx(-2677 / (8641 / 300))
    assert fz == pytest.approx(-3316 / (6049 / 2000))
    # Each axis has its own factor (the double-scaling / Fz-for-all bug is absent).
    assert report.fx.counts_per_n != report.fy.counts_per_n != report.fz.counts_per_n


# ----------------------------------------------------------------- 6-axis recording


@pytest.fixture(scope="module")
def six_axis():
    frames, dec = decode_in_chunks(recording("6axis-stream-with-faults.bin"), 1)
    return frames, dec


def test_6axis_accepts_exactly_ten_frames(six_axis):
    frames, dec = six_axis
    assert len(frames) == 10
    data = [f for f in frames if isinstance(f, DataFrame)]
    undoc = [f for f in frames if isinstance(f, UndocumentedFrame)]
    assert len(data) == 8 and len(undoc) == 2
    assert all(f.kind is FrameKind.DATA_1CH_6AXIS and f.status == 0 for f in data)
    assert [u.header for u in undoc] == [bytes((170, 1, 94, 14)), bytes((170, 1, 194, 14))]
    assert all(len(u.payload) == 14 for u in undoc)
    assert dec.stats.undocumented_skipped == 2 and dec.stats.data_frames == 8


def test_6axis_first_frame_values(six_axis):
    frames, _ = six_axis
    first = frames[0]
    assert first.counter == 8987
    assert first.forces_counts == (-251, 37, -430)
    assert first.torques_counts == (96, -925, 6)


def test_6axis_damage_is_rejected_and_counted(six_axis):
    frames, dec = six_axis
    st = dec.stats
    good_bytes = 8 * 22 + 2 * 20
    assert st.bytes_rejected == 311 - good_bytes == 95
    assert st.frames_rejected >= 1 and st.headers_rejected >= 1
    assert dec.pending_bytes == 0


# ---------------------------------------------------------------------- decoder rules


def frame3(counter: int, counts=(1, 2, 3), status: int = 0) -> bytes:
    return encode_data_frame(counter, status, counts)


def test_resync_restarts_after_the_rejected_candidate_not_after_the_frame():
    # A damaged frame whose payload hides the start of a good frame: a decoder that skips the
    # whole candidate loses the good one.
    good = frame3(7, (100, -200, 300))
    damaged = bytes((170, 7, 8, 10)) + good[:12]  # claims 16 bytes, swallows part of `good`
    d = FrameDecoder()
    out = d.feed(damaged + good)
    assert out == [DataFrame(FrameKind.DATA_1CH_3AXIS, 7, 0, (100, -200, 300))]
    # Two bad candidates: the damaged frame and the truncated copy of `good` inside it.
    assert d.stats.frames_rejected == 2 and d.stats.bytes_rejected == 16


def test_partial_header_match_does_not_consume_the_next_frame():
    d = FrameDecoder()
    out = d.feed(bytes((170, 7)) + frame3(1))
    assert len(out) == 1 and out[0].counter == 1
    assert d.stats.bytes_rejected == 2


def test_unknown_header_is_rejected_one_byte_at_a_time():
    d = FrameDecoder()
    out = d.feed(bytes((170, 9, 9, 200)) + frame3(5))
    assert [f.counter for f in out] == [5]
    assert d.stats.headers_rejected == 1 and d.stats.bytes_rejected == 4


def test_four_channel_frame_and_replies_decode():
    counts = tuple(range(-6, 6))
    d = FrameDecoder()
    out = d.feed(
        encode_data_frame(3, 0, counts, FrameKind.DATA_4CH_3AXIS)
        + encode_config_ack(0)
        + encode_serial_reply("ISE0A129")
    )
    assert len(encode_data_frame(3, 0, counts, FrameKind.DATA_4CH_3AXIS)) == 34
    assert out[0].channels_counts == ((-6, -5, -4), (-3, -2, -1), (0, 1, 2), (3, 4, 5))
    assert out[1] == ConfigAck(0)
    assert out[2] == SerialNumberReply("ISE0A129")


def test_counter_gaps_wrap_and_step_equal_to_the_divisor():
    t = CounterTracker()
    for c in (65500, 65510, 65520, 65530, 4, 14, 44, 54):  # step 10, wraps, one gap of 2
        t.observe(c)
    assert t.step == 10 and t.gaps == 1 and t.frames_missing == 2
    t2 = CounterTracker()
    for c in (65534, 65535, 0, 1, 1, 5):
        t2.observe(c)
    assert t2.step == 1 and t2.duplicates == 1 and t2.frames_missing == 3


def test_gap_detection_through_the_decoder():
    d = FrameDecoder()
    d.feed(b"".join(frame3(c) for c in (10, 11, 12, 15, 16)))
    assert d.stats.gaps == 1 and d.stats.frames_missing == 2


# ------------------------------------------------------------------------- builders


def test_config_frame_matches_the_documented_example():
    assert list(config_frame(Speed.HZ_100, Filter.HZ_15, Zero.REMOVE)) == [
        170,
        0,
        50,
        3,
        10,
        4,
        0,
        0,
        237,
    ]
    f = config_frame(Speed.HZ_1000, Filter.NONE, Zero.TARE)
    assert len(f) == 9 and int.from_bytes(f[7:], "big") == 223 + 1 + 0 + 255


def test_serial_number_request_bytes():
    assert list(serial_number_request()) == [171, 0, 18, 8, 0, 197]


def test_speed_and_filter_enums_carry_the_documented_bytes():
    assert [s.value for s in Speed] == [0, 1, 3, 10, 33, 100]
    assert [f.value for f in Filter] == [0, 1, 2, 3, 4, 5, 6]
    assert Speed.from_hz(333) is Speed.HZ_333 and Speed.from_hz(100).period_s == 0.01
    assert Filter.from_hz(1.5) is Filter.HZ_1_5 and Filter.from_hz(0) is Filter.NONE
    with pytest.raises(ValueError):
        Speed.from_hz(200)


def test_retare_is_an_edge_remove_wait_tare_then_drop():
    seq = retare_sequence(Speed.HZ_100, Filter.HZ_15)
    assert isinstance(seq[0], Send) and seq[0].data[6] == Zero.REMOVE.value
    assert isinstance(seq[1], Wait) and seq[1].duration_s >= 0.002
    assert isinstance(seq[2], Send) and seq[2].data[6] == Zero.TARE.value
    assert isinstance(seq[-1], DropBuffered)


# --------------------------------------------------------------------------- status


def test_status_word_decodes_into_named_faults():
    word = (2 << 13) | (4 << 10) | (1 << 7) | (1 << 3) | 2
    s = Status.decode(word)
    assert Fault.COMMUNICATION_ERROR in s.faults and Fault.SENSOR_TEMPERATURE in s.faults
    assert Fault.OVERLOAD_FZ in s.faults and Fault.SEVERAL_SENSORS in s.faults
    assert s.faulty_sensor == 2 and s.overloaded and s.in_error and not s.ok
    assert "overload Fz" in s.describe() and "DAQ communication error" in s.describe()
    assert Status.decode(1 << 9).names() == ["overload Fx"]
    assert Status.decode(1 << 13).names() == ["DAQ error"]
    assert Status.decode(1 << 10).names() == ["sensor not detected"]
    assert Status.decode(0).ok and Status.decode(0).describe() == "ok"
    assert encode_status(Fault.OVERLOAD_FX | Fault.SENSOR_FAILURE, 3) == (1 << 9) | (1 << 11) | 3


# -------------------------------------------------------------------------- scaling


def test_shipped_nominal_report_matches_hardware_facts():
    r = load_report(ROOT / "calibration" / "OMD-20-SE-40N.toml")
    assert r == OMD_20_SE_40N_NOMINAL.__class__(
        model="OMD-20-SE-40N", fx=r.fx, fy=r.fy, fz=r.fz, serial="", source=r.source
    )
    assert (r.fx.capacity_n, r.fx.counts_at_capacity, r.fx.counts_per_n) == (20.0, 10000, 500.0)
    assert (r.fz.capacity_n, r.fz.counts_at_capacity, r.fz.counts_per_n) == (40.0, 16000, 400.0)
    assert r.to_newtons((500, -1000, 16000)) == (1.0, -2.0, 40.0)
    assert r.fx == OMD_20_SE_40N_NOMINAL.fx and r.fz == OMD_20_SE_40N_NOMINAL.fz


@pytest.mark.parametrize(
    "text",
    [
        "model='x'\n[fx]\ncapacity_n=20\ncounts_at_capacity=10000\n",  # missing axes
        "[fx]\ncapacity_n=20\ncounts_at_capacity=10000\ncounts_per_n=400\n"
        "[fy]\ncapacity_n=20\ncounts_at_capacity=10000\n[fz]\ncapacity_n=40\ncounts_at_capacity=16000\n",
        "not toml [",
    ],
)
def test_inconsistent_or_broken_reports_are_refused(text):
    with pytest.raises(SensitivityReportError):
        parse_report(text)


def test_random_frames_roundtrip_through_builder_and_decoder():
    rng = random.Random(4)
    frames = [
        (
            rng.randrange(65536),
            rng.randrange(65536),
            tuple(rng.randrange(-32768, 32768) for _ in range(3)),
        )
        for _ in range(200)
    ]
    d = FrameDecoder()
    out = d.feed(b"".join(encode_data_frame(c, s, v) for c, s, v in frames))
    assert [(f.counter, f.status, f.counts) for f in out] == frames
