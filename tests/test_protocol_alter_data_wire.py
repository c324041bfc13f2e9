"""ALTER_DATA's encoder against protocols/val2-alter.md alone: MSG-5 (value x scale in
binary64, nearest count, ties to even, then the range check naming the field) and MSG-14
(echo, then six 12-bit two's-complement counts, two per three bytes, low bits first).

The reference below is written from those two rules, not from the codec, so a faster
encoder cannot drift from the spec without failing here."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from valter.protocol.messages import AlterData, CycleRequest, FieldRangeError, Status, decode

SCALES = (100, 100, 100, 1000, 1000, 1000)  # MSG-14: 0.01 mm, 0.001 deg
AXES = ("dx", "dy", "dz", "rx", "ry", "rz")


def spec_bytes(echo: int, values: tuple[float, ...]) -> bytes:
    """MSG-5 and MSG-14 as the spec words them."""
    counts = []
    for value, scale in zip(values, SCALES, strict=True):
        count = round(value * scale)  # Python's round: nearest, ties to even
        assert -2048 <= count <= 2047
        counts.append(count & 0xFFF)
    out = bytearray((0x11, echo))
    for a, b in zip(counts[0::2], counts[1::2], strict=True):
        out += bytes((a & 0xFF, (a >> 8) | (b & 0x0F) << 4, b >> 4))
    return bytes(out)


def test_the_spec_example() -> None:
    data = AlterData(7, 1.23, -20.48, 20.47, 0.001, -2.048, 2.047)
    assert data.encode().hex(" ") == "11 07 7b 00 80 ff 17 00 00 f8 7f"


@pytest.mark.parametrize("axis", range(6))
def test_every_count_of_every_field_encodes_as_the_spec_says(axis: int) -> None:
    """Each of the 4096 counts, as a decoder gives it (count / scale), in each field, with
    its neighbour field at the opposite end so the nibbles shared by a pair are checked."""
    for count in range(-2048, 2048):
        values = [0.0] * 6
        values[axis] = count / SCALES[axis]
        values[axis ^ 1] = -(count + 1) / SCALES[axis ^ 1]
        data = AlterData(count & 0xFF, *values)
        wire = data.encode()
        assert wire == spec_bytes(count & 0xFF, tuple(values)), (axis, count)
        assert decode(wire) == data


def _in_range(scale: int) -> st.SearchStrategy[float]:
    edge = 2047.49 / scale
    return st.floats(-2048.49 / scale, edge, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(
    echo=st.integers(0, 255),
    values=st.tuples(*(_in_range(s) for s in SCALES)),
)
def test_any_value_in_range_rounds_as_msg_5_says(echo: int, values: tuple[float, ...]) -> None:
    assert AlterData(echo, *values).encode() == spec_bytes(echo, values)


@pytest.mark.parametrize(
    ("axis", "value", "count"),
    [
        (0, 0.005, 0),  # 0.5: a tie, to even
        (1, 0.015, 2),  # 1.5: a tie, to even
        (2, 0.025, 2),  # 2.5: a tie, to even
        (0, -0.015, -2),
        (1, 20.465, 2046),  # 2046.5: a tie, to even
        (2, 0.035, 4),  # 3.5000000000000004: not a tie in binary64
        (0, 1.005, 100),  # 100.49999999999999: the decimal would round up
        (3, 0.0005, 0),  # 0.5 (0.001 deg): a tie, to even
        (4, 0.0015, 2),
    ],
)
def test_halfway_values_round_in_binary64_ties_to_even(axis: int, value: float, count: int) -> None:
    """The spec rounds value x scale as computed in binary64, not the decimal value."""
    values = [0.0] * 6
    values[axis] = value
    wire = AlterData(0, *values).encode()
    assert wire == spec_bytes(0, tuple(values))
    assert round(decode(wire).vector[axis] * SCALES[axis]) == count


@pytest.mark.parametrize("axis", range(6))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e300, 2048, -2049])
def test_a_value_the_field_cannot_carry_is_refused_by_name(axis: int, bad: float) -> None:
    """Non-finite, huge, or one count past either end of the 12-bit range."""
    values = [0.0] * 6
    values[axis] = bad / SCALES[axis] if isinstance(bad, int) else bad
    with pytest.raises(FieldRangeError, match=rf"ALTER_DATA\.{AXES[axis]} "):
        AlterData(1, *values).encode()


def test_the_first_field_refused_is_named() -> None:
    with pytest.raises(FieldRangeError, match=r"ALTER_DATA\.dy "):
        AlterData(1, dy=30.0, rz=-5.0).encode()


def test_every_status_byte_decodes_to_its_bits() -> None:
    """MSG-6: unassigned status bits are kept (and ignored), never refused."""
    for value in range(256):
        payload = bytes((0x02, 0x34, 0x12, value, 0))
        request = decode(payload)
        assert isinstance(request, CycleRequest)
        assert request.status == Status(value) and int(request.status) == value
        assert request.encode() == payload
