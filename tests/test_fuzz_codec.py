"""Fuzzing of the framer, the message decoders and the link with random and mutated
streams: no input raises, and a valid frame surrounded by noise is never lost.

The default run (``make test``) draws a few thousand hypothesis examples; ``make fuzz``
(VALTER_FUZZ=1, ``-m fuzz``) draws many more and adds a seeded mutation run of at least
1,000,000 inputs.
"""

from __future__ import annotations

import contextlib
import os
import random
from collections import Counter

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from valter import protocol
from valter.protocol.ddcmp import (
    DEL,
    DLE,
    ENQ,
    SOH,
    SYN,
    ControlFrame,
    DataFrame,
    FrameError,
    Framer,
    ack,
    nak,
    rep,
    stack,
    strt,
)

FUZZ = os.environ.get("VALTER_FUZZ") == "1"
EXAMPLES = 50_000 if FUZZ else 800
FAST = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

seq = st.integers(0, 255)
payloads = st.binary(min_size=1, max_size=64)
data_frames = st.builds(
    DataFrame, num=seq, resp=seq, data=payloads, qsync=st.booleans(), select=st.booleans()
)
control_frames = st.one_of(
    seq.map(ack),
    st.tuples(seq, st.sampled_from([1, 2, 3, 8, 9, 16, 17])).map(lambda t: nak(t[0], t[1])),
    seq.map(rep),
    st.just(strt()),
    st.just(stack()),
)
frames = st.one_of(data_frames, control_frames)
NOT_START = [b for b in range(256) if b not in (SOH, ENQ, DLE)]
clean_noise = st.lists(st.sampled_from(NOT_START), max_size=40).map(bytes)


def chunks(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts})
    parts, last = [], 0
    for p in [*points, len(data)]:
        parts.append(data[last:p])
        last = p
    return parts


def decode_all(data: bytes, cuts: list[int]) -> list[object]:
    framer = Framer()
    out: list[object] = []
    for part in chunks(data, cuts):
        out += framer.feed(part)
    return out + framer.close()


@FAST
@given(st.binary(max_size=600), st.lists(st.integers(0, 10_000), max_size=8))
def test_framer_never_raises_on_random_bytes(data: bytes, cuts: list[int]) -> None:
    items = decode_all(data, cuts)
    assert all(isinstance(i, DataFrame | ControlFrame | FrameError) or i for i in items)


@FAST
@given(st.lists(frames, min_size=1, max_size=6), st.lists(clean_noise, min_size=7, max_size=7),
       st.lists(st.integers(0, 10_000), max_size=10))  # fmt: skip
def test_no_valid_frame_lost_in_noise(frame_list, noises, cuts) -> None:
    stream = b"".join(n + f.encode() for n, f in zip(noises, frame_list, strict=False))
    stream += noises[-1]
    got = [i for i in decode_all(stream, cuts) if not isinstance(i, FrameError)]
    assert got == frame_list


@FAST
@given(st.lists(frames, min_size=1, max_size=4), st.binary(max_size=30), st.binary(max_size=30))
def test_frames_survive_arbitrary_noise_unless_a_false_frame_validates(frame_list, pre, post):
    """Arbitrary noise may contain a start byte whose 8 bytes happen to pass the header CRC
    (p = 2^-16 per position); only then may it swallow part of a real frame."""
    stream = pre + b"".join(f.encode() for f in frame_list) + post
    got = [i for i in decode_all(stream, []) if not isinstance(i, FrameError)]
    found = [f for f in frame_list if f in got]
    spurious = [g for g in got if g not in frame_list]
    assert found == frame_list or spurious


@FAST
@given(st.lists(frames, min_size=1, max_size=5), st.data())
def test_mutated_streams_never_raise(frame_list, data) -> None:
    stream = bytearray(b"".join(f.encode() for f in frame_list))
    for _ in range(data.draw(st.integers(1, 6))):
        op = data.draw(st.sampled_from(["flip", "drop", "insert", "dup"]))
        i = data.draw(st.integers(0, max(0, len(stream) - 1)))
        if op == "flip" and stream:
            stream[i] ^= 1 << data.draw(st.integers(0, 7))
        elif op == "drop" and stream:
            del stream[i]
        elif op == "insert":
            stream[i:i] = data.draw(st.binary(min_size=1, max_size=4))
        elif stream:
            stream[i:i] = stream[i : i + data.draw(st.integers(1, 10))]
    decode_all(bytes(stream), [])
    link = protocol.Link()
    link.start(0.0)
    link.receive(bytes(stream), 0.1)
    link.tick(5.0)


@FAST
@given(st.binary(max_size=80))
def test_message_decoder_raises_only_message_error(payload: bytes) -> None:
    try:
        message = protocol.decode(payload)
    except protocol.MessageError:
        return
    assert protocol.decode(message.encode()) == message


messages = st.one_of(
    st.builds(
        protocol.AlterData,
        st.integers(0, 255),
        *[st.integers(-2048, 2047).map(lambda c: c / 100) for _ in range(3)],
        *[st.integers(-2048, 2047).map(lambda c: c / 1000) for _ in range(3)],
    ),
    st.builds(
        protocol.CycleRequest,
        st.integers(0, 65535),
        st.integers(0, 31).map(protocol.Status),
        st.integers(0, 5),
        st.lists(st.integers(-32768, 32767).map(lambda c: c / 100), max_size=6).map(tuple),
    ),
    st.builds(
        protocol.AlterStart,
        st.integers(0, 3).map(protocol.AlterMode),
        st.integers(1000, 65535),
        st.integers(1, 4),
        st.integers(0, 255),
        st.integers(0, 6),
    ),
    st.builds(protocol.AlterEnd, st.integers(0, 65535), st.sampled_from(protocol.EndReason)),
    st.builds(
        protocol.Error,
        st.integers(0, 65535),
        st.sampled_from(protocol.ErrorCode),
        st.integers(-32768, 32767),
    ),
    st.just(protocol.LocationQuery()),
)


@FAST
@given(messages)
def test_message_round_trip(message) -> None:
    assert protocol.decode(message.encode()) == message


@pytest.mark.fuzz
def test_mutation_fuzz_one_million_inputs() -> None:
    """Seeded mutation of valid traffic: 1,000,000 inputs through framer, decoder and link;
    no exception, and every intact frame decoded but where a false frame explains it."""
    rng = random.Random(20261212)
    base = [
        DataFrame(num=n, resp=n ^ 0x5A, data=protocol.AlterData(n, dz=0.5).encode()).encode()
        for n in range(256)
    ] + [ack(3).encode(), nak(4, 2).encode(), rep(9).encode(), strt().encode(), stack().encode()]
    framer = Framer()
    link = protocol.Link()
    link.start(0.0)
    inputs = 0
    intact: Counter[bytes] = Counter()
    decoded: Counter[bytes] = Counter()
    while inputs < 1_000_000:
        frame = rng.choice(base)
        mutated = bytearray(frame)
        kind = rng.random()
        if kind < 0.3:
            mutated[rng.randrange(len(mutated))] ^= 1 << rng.randrange(8)
        elif kind < 0.4:
            del mutated[rng.randrange(len(mutated))]
        elif kind < 0.5:
            mutated[rng.randrange(len(mutated)) :] = b""
        noise = bytes(rng.choice((SYN, DEL, 0x00, 0x42, 0x13)) for _ in range(rng.randrange(4)))
        items = framer.feed(noise + bytes(mutated))
        if kind >= 0.5:
            intact[frame] += 1
        decoded.update(i.encode() for i in items if not isinstance(i, FrameError))
        link.receive(noise + bytes(mutated), inputs * 1e-3)
        for item in items:
            if isinstance(item, DataFrame):
                with contextlib.suppress(protocol.MessageError):
                    protocol.decode(item.data)
        inputs += 1
    decoded.update(i.encode() for i in framer.close() if not isinstance(i, FrameError))
    lost = sum(max(0, n - decoded[f]) for f, n in intact.items())
    # Bytes can form a valid frame by chance: a fragment whose CRCs pass (p = 2^-16 each),
    # or a frame cut one byte short whose missing byte the next chunk happens to supply.
    # Any receiver must take those as frames; only such an extra frame may swallow the
    # start of a real one.
    extra = sum(max(0, n - intact[f]) for f, n in decoded.items())
    assert lost <= extra, f"{lost} of {intact.total()} intact frames lost, {extra} extra"
