"""prefetched(): same items in order, bounded read-ahead, errors in place, clean early stop."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest

from edge.sources.prefetch import prefetched


def test_items_come_in_order_and_end() -> None:
    assert list(prefetched(range(50), depth=3)) == list(range(50))
    assert list(prefetched([], depth=1)) == []


def test_read_ahead_is_bounded_by_the_depth() -> None:
    produced: list[int] = []

    def source() -> Iterator[int]:
        for i in range(100):
            produced.append(i)
            yield i

    it = prefetched(source(), depth=2)
    assert next(it) == 0
    time.sleep(0.3)  # let the reader run as far as it may
    # consumed 1, queue holds 2, the reader holds one more waiting for a slot
    assert len(produced) <= 1 + 2 + 1
    it.close()


def test_an_error_reaches_the_consumer_where_it_happened() -> None:
    def source() -> Iterator[int]:
        yield 1
        yield 2
        raise RuntimeError("frame 3 is corrupt")

    it = prefetched(source(), depth=4)
    assert next(it) == 1
    assert next(it) == 2
    with pytest.raises(RuntimeError, match="frame 3 is corrupt"):
        next(it)


def test_closing_early_stops_the_reader_thread() -> None:
    def endless() -> Iterator[int]:
        i = 0
        while True:
            yield i
            i += 1

    before = {t.ident for t in threading.enumerate()}
    it = prefetched(endless(), depth=2, name="test-prefetch")
    assert [next(it) for _ in range(5)] == [0, 1, 2, 3, 4]
    it.close()
    alive = [t for t in threading.enumerate() if t.ident not in before and t.is_alive()]
    assert not [t for t in alive if t.name == "test-prefetch"]


def test_depth_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        next(prefetched(range(3), depth=0))
