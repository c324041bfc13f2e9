"""Every golden vector in protocols/vectors/ through the codec, in both directions."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from tests import link_vectors, vector_builder
from valter.protocol import ddcmp
from valter.protocol.ddcmp import ControlFrame, ControlType, DataFrame, Framer
from valter.protocol.describe import describe, message_fields, message_from_fields
from valter.protocol.messages import FieldRangeError, MessageError, decode

VECTORS = Path(__file__).resolve().parent.parent / "protocols" / "vectors"


def load(name: str) -> dict:
    return json.loads((VECTORS / name).read_text())


@pytest.mark.parametrize("name", sorted(vector_builder.FILES))
def test_vector_files_match_their_builder(name: str) -> None:
    assert (VECTORS / name).read_text() == vector_builder.render(name), (
        f"{name} drifted from tests/vector_builder.py; regenerate deliberately with "
        "`python -m tests.vector_builder --write` and review the diff"
    )


MESSAGES = load("messages.json")
FRAMES = load("frames.json")
LINK = load("link.json")


@pytest.mark.parametrize("vector", MESSAGES["vectors"], ids=lambda v: v["name"])
def test_message_vectors_both_ways(vector: dict) -> None:
    payload = bytes.fromhex(vector["payload_hex"])
    assert message_fields(decode(payload)) == vector["message"]
    assert message_from_fields(vector["message"]).encode() == payload


@pytest.mark.parametrize("vector", MESSAGES["invalid_payloads"], ids=lambda v: v["name"])
def test_invalid_payloads_are_refused(vector: dict) -> None:
    with pytest.raises(MessageError, match=None) as err:
        decode(bytes.fromhex(vector["payload_hex"]))
    assert vector["error_contains"] in str(err.value)


@pytest.mark.parametrize("vector", MESSAGES["out_of_range"], ids=lambda v: v["name"])
def test_out_of_range_fields_name_field_value_and_range(vector: dict) -> None:
    with pytest.raises(FieldRangeError) as err:
        message_from_fields(vector["message"]).encode()
    assert err.value.field == vector["field"]
    assert err.value.value == vector["value"]
    assert vector["field"] in str(err.value) and "allowed range" in str(err.value)


def _rebuild(item: dict) -> bytes:
    if item["kind"] == "data":
        return DataFrame(
            num=item["num"],
            resp=item["resp"],
            data=bytes.fromhex(item["data"]),
            addr=item["addr"],
            qsync=item["qsync"],
            select=item["select"],
        ).encode()
    return ControlFrame(
        ControlType[item["type"]],
        resp=item["resp"],
        num=item["num"],
        subtype=item["subtype"],
        addr=item["addr"],
        qsync=item["qsync"],
        select=item["select"],
    ).encode()


@pytest.mark.parametrize("vector", FRAMES["vectors"], ids=lambda v: v["name"])
def test_frame_vectors_decode(vector: dict) -> None:
    data = bytes.fromhex(vector["hex"])
    framer = Framer()
    assert [describe(i) for i in framer.feed(data) + framer.close()] == vector["items"]
    one_by_one = Framer()
    items = [describe(i) for b in data for i in one_by_one.feed(bytes((b,)))]
    assert items + [describe(i) for i in one_by_one.close()] == vector["items"]


@pytest.mark.parametrize("vector", FRAMES["vectors"], ids=lambda v: v["name"])
def test_frame_vectors_encode(vector: dict) -> None:
    for item in vector["items"]:
        if item["kind"] in ("data", "control"):
            assert _rebuild(item).hex(" ") == item["hex"]
    fill = {f"{ddcmp.SYN:02x}", f"{ddcmp.DEL:02x}"}
    if all(i["kind"] in ("data", "control") for i in vector["items"]) and not (
        fill & set(vector["hex"].split())
    ):
        assert "".join(i["hex"] for i in vector["items"]).replace(" ", "") == vector["hex"].replace(
            " ", ""
        )


def test_named_error_vectors_report_the_documented_nak() -> None:
    by_name = {v["name"]: v["items"] for v in FRAMES["vectors"]}
    assert by_name["bad-header-crc"][0]["nak_reason"] == "HEADER_CRC"
    assert by_name["bad-data-crc"][0]["nak_reason"] == "DATA_CRC"
    assert by_name["bad-data-crc"][0]["resp"] == 2
    assert by_name["over-long-count"][0]["nak_reason"] == "MESSAGE_TOO_LONG"
    assert by_name["unknown-control-type"][0]["nak_reason"] == "HEADER_FORMAT"
    assert by_name["truncated-data"][-1]["error"] == "truncated"
    assert [i["num"] for i in by_name["sequence-wrap"]] == [255, 0]
    for name in ("noise-before-frame", "false-start-in-noise", "frame-inside-failed-frame"):
        assert by_name[name][-1]["kind"] == "data", name
    assert [i["kind"] for i in by_name["fill-between-frames"]] == ["data", "control"]
    assert not any("nak_reason" in i for i in by_name["noise-burst-no-nak"])  # FRM-9
    assert by_name["foreign-address"][0]["error"] == "address"  # FRM-16
    assert "nak_reason" not in by_name["foreign-address"][0]
    assert by_name["maintenance-as-received"][0]["hex"].startswith("90 02 00 05 06")  # FRM-4


@pytest.mark.parametrize("trace", LINK["traces"], ids=lambda t: t["name"])
def test_link_traces_replay(trace: dict) -> None:
    assert link_vectors.run_script(trace["script"]) == trace["transcript"]


def test_link_trace_recoveries_deliver_exactly_once() -> None:
    for trace in [t for t in LINK["traces"] if any(s["op"] == "send" for s in t["script"])]:
        received = [e for row in trace["transcript"] for e in row["events"]]
        assert received.count("MessageReceived") == 1, trace["name"]


SPEC_RULES = frozenset(
    re.findall(r"^- \*\*([A-Z]{3}-\d+)\*\*", (VECTORS.parent / "val2-alter.md").read_text(), re.M)
)


def _all_vectors() -> list[dict]:
    return [
        *MESSAGES["vectors"],
        *MESSAGES["invalid_payloads"],
        *MESSAGES["out_of_range"],
        *FRAMES["vectors"],
        *LINK["traces"],
    ]


@pytest.mark.parametrize("vector", _all_vectors(), ids=lambda v: v["name"])
def test_every_vector_cites_rules_the_spec_has(vector: dict) -> None:
    assert vector["rules"], f"{vector['name']} illustrates no rule"
    unknown = set(vector["rules"]) - SPEC_RULES
    assert not unknown, f"{vector['name']} cites {sorted(unknown)}, not in the spec"


def test_crc_check_value() -> None:
    from valter.protocol.crc import crc16

    assert crc16(b"123456789") == 0xBB3D
    frame = ddcmp.ack(3).encode()
    assert crc16(frame) == 0
