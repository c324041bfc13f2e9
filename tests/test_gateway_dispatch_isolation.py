"""Dispatch (gateway/dispatch.py): one event that raises does not lose the others of its
read, and a session that ends without ALTER_END (SES-3 replacement, VER-3 refusal) is
closed in the books like any other."""

from __future__ import annotations

import pytest

from gateway.config import build_config
from gateway.loop import Gateway
from gateway.session import LinkNotice, NoticeKind, Started
from valter.protocol import AlterMode, AlterStart, CycleRequest


@pytest.fixture
def gateway() -> Gateway:
    return Gateway(build_config({"correct": False}))  # not run: no port, no threads


def _started(first: int) -> Started:
    return Started(AlterStart(AlterMode.CUMULATIVE | AlterMode.WORLD, first_cycle=first), 0.005)


def test_an_event_that_raises_is_counted_and_the_rest_of_the_read_is_handled(gateway) -> None:
    def broken(request, read_ns):
        raise MemoryError("a hostile input")

    gateway.on_request = broken
    gateway.handle([CycleRequest(3), LinkNotice(NoticeKind.UP, "")], 0)
    assert gateway.books.counters["event_errors"] == 1
    assert gateway.books.counters["link_up"] == 1  # the event after it was still handled


def test_a_replaced_session_is_counted_as_ended(gateway) -> None:  # SES-3
    gateway.handle([_started(10)], 0)
    gateway.handle([_started(50)], 0)
    assert gateway.books.stats.sessions == 1
    assert gateway.path.start is not None and gateway.path.start.first_cycle == 50


def test_a_session_refused_for_its_version_is_closed(gateway) -> None:  # VER-3
    gateway.handle([_started(10)], 0)
    gateway.handle([LinkNotice(NoticeKind.VERSION, "val2-alter/3")], 0)
    assert gateway.books.stats.sessions == 1 and gateway.path.start is None
