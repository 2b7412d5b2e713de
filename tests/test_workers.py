"""Targets built in worker processes: in order, from a fresh anatomy each, and a clear error
when a worker dies."""

import os
from types import SimpleNamespace

import pytest

from afm.builder.workers import in_order
from afm.errors import AFMError


class Shared:
    """Stands in for a Synthesizer: counts how often its anatomy was reset."""

    def __init__(self) -> None:
        self.resets = 0
        self.anatomy = SimpleNamespace(forget_systems=self._reset)

    def _reset(self) -> None:
        self.resets += 1


def square_and_pid(shared: Shared, item: int) -> tuple[int, int, int]:
    return item * item, os.getpid(), shared.resets


def die_on_three(shared: Shared, item: int) -> int:
    if item == 3:
        os._exit(1)  # a worker killed, as by the kernel when out of memory
    return item


@pytest.mark.parametrize("jobs", [1, 2])
def test_results_come_in_order_each_from_a_fresh_anatomy(jobs):
    shared = Shared()
    results = list(in_order(square_and_pid, shared, list(range(8)), jobs))
    assert [r[0] for r in results] == [i * i for i in range(8)]
    workers = {r[1] for r in results}
    assert (os.getpid() in workers) == (jobs == 1)
    if jobs == 1:
        assert [r[2] for r in results] == list(range(1, 9))  # reset before every item
    else:
        assert all(r[2] >= 1 for r in results)


def fail_on_two(shared: Shared, item: int) -> int:
    if item == 2:
        raise ValueError(f"item {item} is bad")
    return item


def test_an_error_in_a_worker_reaches_the_caller():
    with pytest.raises(ValueError, match="item 2 is bad"):
        list(in_order(fail_on_two, Shared(), list(range(6)), 2))


def test_a_worker_that_dies_is_an_error_naming_the_jobs():
    with pytest.raises(AFMError, match="worker process of the build died.*--jobs than 2"):
        list(in_order(die_on_three, Shared(), list(range(6)), 2))
