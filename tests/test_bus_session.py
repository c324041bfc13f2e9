"""Real Zenoh sessions on loopback (multicast off, per-test ports) through valter.bus."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from tests.test_bus_codec import make_status
from valter.bus import (
    GatewayStatus,
    LatestSubscriber,
    StatusQueryable,
    add_zenoh_arguments,
    config_from_file,
    declare_stream_publisher,
    free_port,
    loopback_config,
    open_session,
    query_json,
    session_config,
    status_key,
    wait_for_subscribers,
)


@pytest.fixture
def pair() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    port = free_port()
    listener = open_session(loopback_config(listen_port=port))
    connector = open_session(loopback_config(connect_ports=[port]))
    yield listener, connector
    connector.close()
    listener.close()


def test_loopback_config_has_no_scouting_and_the_given_endpoints() -> None:
    config = loopback_config(listen_port=7000, connect_ports=[7001])
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7000"]
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7001"]
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("scouting/gossip/enabled")) is False
    assert json.loads(loopback_config().get_json("listen/endpoints")) == []


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    return parser.parse_args(list(argv))


def test_config_from_file_and_flags(tmp_path: Path) -> None:
    path = tmp_path / "z.json5"
    path.write_text(
        "{ // comments and trailing commas are JSON5\n"
        "  mode: 'peer', scouting: {multicast: {enabled: false}},\n"
        "  listen: {endpoints: ['tcp/127.0.0.1:7100']},\n}"
    )
    config = config_from_file(path)
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7100"]
    args = _args("--zenoh-config", str(path), "--connect", "tcp/127.0.0.1:7200")
    config = session_config(args.zenoh_config, args.listen, args.connect)
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7200"]
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7100"]
    default = session_config()
    assert json.loads(default.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("{mode: ", "not valid JSON5"),
        ("[1]", "allowed: object"),
        ("{mode: 'bogus'}", "refused"),
        ("{a: " + "[" * 50_000 + "]" * 50_000 + "}", "nested too deeply"),
        ("{mode: 'peer', x: '\udcff'}", "not UTF-8"),
        # plain JSON after line comments (read by the json module): the same verdicts
        ('// a comment\n{"a": ' + "[" * 50_000 + "]" * 50_000 + "}", "nested too deeply"),
        ("// a comment\n[1]", "allowed: object"),
        ('// a comment\n{"mode": "bogus"}', "refused"),
    ],
)
def test_bad_config_files_are_named(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "bad.json5"
    path.write_bytes(text.encode("utf-8", "surrogateescape"))  # "\udcff" is the byte 0xff
    with pytest.raises(ValueError, match=needle) as info:
        config_from_file(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    "text",
    [
        '// written by keys init\n// secret\n{"mode": "peer", "listen": {"endpoints": []}}',
        '  // indented\n{"a": [1, 2.5, -3e2, true, null, "x//y"]}',
        '{"a": 1}',
        "// JSON5 after the comment\n{a: 1, b: [2,],}",
        '// a comment\n{"a": 1 /* inline */}',
        '{"a": NaN, "b": Infinity}',
        '// comment ended by CR\r{"a": 1}',
        # characters Python splits or strips on where JSON5 does not (json5 refuses all)
        '// c\x0c{"a": 1}',
        '// c\x0b{"a": 1}',
        '// c\x85{"a": 1}',
        '\x1f// c\n{"a": 1}',
        '// c\r"x"\n{"a": 1}',
        "// only a comment",
    ],
)
def test_config_text_reads_as_json5_reads_it(text: str) -> None:
    """protocols/zenoh.md: a config file is JSON5; the JSON shortcut gives json5's value,
    or refuses what json5 refuses."""
    import json5

    from valter.bus.config import loads_json5

    try:
        expected = json.dumps(json5.loads(text))
    except ValueError:
        with pytest.raises(ValueError):
            loads_json5(text)
    else:
        assert json.dumps(loads_json5(text)) == expected


def test_an_endless_config_file_is_read_no_further_than_the_bound() -> None:
    with pytest.raises(ValueError, match="larger than 1048576 bytes"):
        config_from_file("/dev/zero")


def test_endpoint_without_protocol_is_refused(capsys) -> None:
    with pytest.raises(ValueError, match="allowed: an endpoint PROTOCOL/ADDRESS"):
        session_config(connect=["127.0.0.1:7447"])
    with pytest.raises(SystemExit) as info:
        _args("--listen", "127.0.0.1:7447")
    assert info.value.code == 2 and "--listen" in capsys.readouterr().err


def test_latest_subscriber_keeps_the_last_value_per_key(pair) -> None:
    listener, connector = pair
    latest = LatestSubscriber(connector, "valter/puma/sensor/*/*", decode_payload=False)
    pubs = {
        name: declare_stream_publisher(listener, f"valter/puma/sensor/ultrasound/{name}")
        for name in ("a", "b")
    }
    for pub in pubs.values():
        assert wait_for_subscribers(pub, 5.0)
    for i in range(5):
        pubs["a"].put(f"a{i}".encode())
    pubs["b"].put(b"b0")
    assert latest.store.wait(
        lambda d: len(d) == 2 and d["valter/puma/sensor/ultrasound/a"].data == b"a4", 5.0
    )
    assert latest.store.get("valter/puma/sensor/ultrasound/b").data == b"b0"
    assert latest.store.count == 6
    latest.close()
    for pub in pubs.values():
        pub.undeclare()


def test_oversized_sample_is_refused_by_its_length_without_a_copy(pair) -> None:
    # issue 11: a 5 MB payload is refused before it is copied or parsed
    listener, connector = pair
    latest = LatestSubscriber(connector, "valter/puma/sensor/*/*", decode_payload=False)
    pub = declare_stream_publisher(listener, "valter/puma/sensor/ultrasound/a")
    assert wait_for_subscribers(pub, 5.0)
    pub.put(b"[" * 5_000_000)
    key = "valter/puma/sensor/ultrasound/a"
    assert latest.store.wait(lambda d: key in d, 10.0)
    message = latest.store.get(key)
    assert message.data == b"" and message.payload is None
    assert "at most 65536 bytes" in message.error.allowed and "5000000" in str(message.error)
    latest.close()
    pub.undeclare()


def test_status_queryable_answers_with_the_payload(pair) -> None:
    listener, connector = pair
    status = GatewayStatus(
        robot="puma", stamp_ns=1, state="idle", uptime_s=1.0, cycles=0, counters={}, message="ok"
    )
    queryable = StatusQueryable(listener, status_key("puma"), lambda: status)
    deadline = time.monotonic() + 5.0
    replies: list = []
    while not replies and time.monotonic() < deadline:
        replies = query_json(connector, status_key("puma"), timeout_s=1.0)
    queryable.close()
    assert len(replies) == 1
    assert (
        GatewayStatus.from_mapping({k: v for k, v in replies[0].items() if k != "schema"}) == status
    )


def test_query_json_leaves_out_replies_that_are_not_bounded_json_objects(pair) -> None:
    listener, connector = pair
    key = status_key("puma")
    status = make_status(state="idle")
    good = StatusQueryable(listener, key, lambda: status)
    bad_replies = [b"[" * 50_000 + b"]" * 50_000, b"\xff not json", b"[1, 2]", b"x" * 70_000]

    def hostile(query) -> None:
        for data in bad_replies:
            query.reply(key, data)

    evil = listener.declare_queryable(key, hostile)
    try:
        deadline = time.monotonic() + 5.0
        replies: list = []
        while not replies and time.monotonic() < deadline:
            replies = query_json(connector, key, timeout_s=1.0)  # no RecursionError
        assert [r["state"] for r in replies] == ["idle"]
    finally:
        evil.undeclare()
        good.close()
