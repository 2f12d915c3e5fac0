"""Property tests: damaged streams never give a frame with a bad checksum, a crash or a stall."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.optoforce.protocol import (
    ConfigAck,
    DataFrame,
    FrameDecoder,
    FrameKind,
    SerialNumberReply,
    UndocumentedFrame,
    encode_config_ack,
    encode_data_frame,
    encode_serial_reply,
)

MAX_FRAME = 34  # longest known frame (4-channel 3-axis)


def reencode(frame) -> bytes:
    if isinstance(frame, DataFrame):
        return encode_data_frame(frame.counter, frame.status, frame.counts, frame.kind)
    if isinstance(frame, ConfigAck):
        return encode_config_ack(frame.error_code)
    if isinstance(frame, SerialNumberReply):
        return encode_serial_reply(frame.serial)
    assert isinstance(frame, UndocumentedFrame)
    body = frame.header + frame.payload
    return body + (sum(body) & 0xFFFF).to_bytes(2, "big")


frame_kind = st.sampled_from(
    [FrameKind.DATA_1CH_3AXIS, FrameKind.DATA_1CH_6AXIS, FrameKind.DATA_4CH_3AXIS]
)
damage = st.one_of(
    st.just(("ok",)),
    st.tuples(st.just("flip"), st.integers(0, 40), st.integers(0, 7)),
    st.tuples(st.just("drop"), st.integers(0, 40)),
    st.tuples(st.just("insert"), st.integers(0, 40), st.integers(0, 255)),
    st.tuples(st.just("splice"), st.integers(1, 30)),  # a cut-off frame inserted before
)


def build(kinds, damages, seed_counts):
    """A stream of frames with unique counters, each damaged or not; returns (bytes, intact)."""
    out = bytearray()
    intact = []
    for i, (kind, dmg) in enumerate(zip(kinds, damages)):
        n = {FrameKind.DATA_1CH_3AXIS: 3, FrameKind.DATA_1CH_6AXIS: 6}.get(kind, 12)
        counts = tuple((seed_counts * (i + 1) * (j + 3)) % 65536 - 32768 for j in range(n))
        frame = bytearray(encode_data_frame(i, 0, counts, kind))
        op = dmg[0]
        if op == "ok":
            intact.append(i)
        elif op == "flip":
            frame[dmg[1] % len(frame)] ^= 1 << dmg[2]
        elif op == "drop":
            del frame[dmg[1] % len(frame)]
        elif op == "insert":
            frame.insert(dmg[1] % (len(frame) + 1), dmg[2])
        elif op == "splice":
            out += encode_data_frame(60000 + i, 0, (1, 2, 3))[: dmg[1] % 16]
            intact.append(i)  # the frame itself is whole; the piece before it is garbage
        out += frame
    return bytes(out), intact


def check_accounting(dec: FrameDecoder, frames) -> None:
    st_ = dec.stats
    accepted = sum(len(reencode(f)) for f in frames)
    assert st_.bytes_in == st_.bytes_rejected + accepted + dec.pending_bytes


@settings(max_examples=150, deadline=None)
@given(
    kinds=st.lists(frame_kind, min_size=1, max_size=25),
    damages=st.lists(damage, min_size=25, max_size=25),
    seed_counts=st.integers(1, 10_000),
    chunks=st.lists(st.integers(1, 40), min_size=1, max_size=20),
)
def test_damaged_streams_yield_only_checksum_valid_frames_and_every_intact_frame(
    kinds, damages, seed_counts, chunks
):
    stream, intact = build(kinds, damages, seed_counts)
    dec = FrameDecoder()
    frames = []
    pos = 0
    k = 0
    while pos < len(stream):
        n = chunks[k % len(chunks)]
        k += 1
        frames += dec.feed(stream[pos : pos + n])
        pos += n
        # No stall: at most one incomplete frame is ever held back.
        assert dec.pending_bytes < MAX_FRAME
    # Every frame given out is checksum-valid bytes that were really in the stream, in order.
    cursor = 0
    for f in frames:
        raw = reencode(f)
        at = stream.find(raw, cursor)
        assert at >= 0, f"decoder invented {f}"
        cursor = at + len(raw)
    check_accounting(dec, frames)
    originals = {f.counter for f in frames if isinstance(f, DataFrame) and f.counter < len(kinds)}
    invented = [f for f in frames if not (isinstance(f, DataFrame) and f.counter < len(kinds))]
    if not invented:  # a chance checksum collision may hide a neighbour; otherwise:
        assert set(intact) <= originals


@settings(max_examples=100, deadline=None)
@given(st.binary(min_size=0, max_size=600), st.integers(1, 64))
def test_random_bytes_never_crash_or_stall(noise, chunk):
    # Bias towards sync bytes and known headers so candidates are common.
    data = bytearray(noise)
    for i in range(0, len(data), 7):
        data[i] = 170
    dec = FrameDecoder()
    frames = []
    for i in range(0, len(data), chunk):
        frames += dec.feed(bytes(data[i : i + chunk]))
        assert dec.pending_bytes < MAX_FRAME
    for f in frames:
        assert reencode(f) in bytes(data)
    check_accounting(dec, frames)
