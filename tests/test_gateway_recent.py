"""gateway.recent.RecentSet, from its docstring: at most ``capacity`` entries, adding one
more forgets the oldest; an entry added again keeps its age."""

from __future__ import annotations

import pytest

from gateway.recent import RecentSet


def test_adding_past_the_capacity_forgets_the_oldest() -> None:
    recent = RecentSet(3)
    for entry in "abcd":
        recent.add(entry)
    assert len(recent) == 3
    assert "a" not in recent and all(e in recent for e in "bcd")


def test_an_entry_added_again_keeps_its_age() -> None:
    recent = RecentSet(2)
    recent.add("a")
    recent.add("b")
    recent.add("a")  # still the oldest
    recent.add("c")
    assert "a" not in recent and "b" in recent and "c" in recent


def test_discard_says_whether_the_entry_was_there() -> None:
    recent = RecentSet(2)
    recent.add(("key", b"data", None, 4))
    assert recent.discard(("key", b"data", None, 4)) is True
    assert recent.discard(("key", b"data", None, 4)) is False
    assert len(recent) == 0


def test_a_capacity_below_one_is_refused_naming_it() -> None:
    with pytest.raises(ValueError, match="capacity 0; allowed: >= 1"):
        RecentSet(0)
