"""paas.placement: the CPU list syntax, its validation at start-up, and pinning every thread."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from paas import placement
from paas.config import ConfigError


@pytest.mark.parametrize(
    ("text", "cpus"),
    [("0", {0}), ("0-1", {0, 1}), ("0,2-3", {0, 2, 3}), (" 1 , 3 ", {1, 3}), ("2-2", {2}), ("", set())],
)
def test_cpu_lists_parse_as_the_kernel_writes_them(text, cpus):
    assert placement.parse_cpus(text) == frozenset(cpus)


@pytest.mark.parametrize("text", ["x", "0,", "1-0", "-1", "0-", "1.5", "0,,1"])
def test_bad_cpu_lists_are_refused(text):
    with pytest.raises(ValueError, match="CPU"):
        placement.parse_cpus(text)


def test_bad_settings_fail_fast_naming_their_source():
    with pytest.raises(ConfigError, match=r"^PAAS_CPUS: 'x'"):
        placement.pin_from("x")
    beyond = max(placement.allowed_cpus()) + 1
    with pytest.raises(ConfigError, match=rf"^--cpus: CPUs \[{beyond}\] are not a subset"):
        placement.pin_from(str(beyond), where="--cpus")


def test_unset_or_empty_leaves_the_placement_alone():
    before = placement.allowed_cpus()
    assert placement.pin_from(None) is None and placement.pin_from("  ") is None
    assert placement.allowed_cpus() == before


def _allowed_of(tid: int) -> frozenset[int]:
    line = next(
        x for x in Path(f"/proc/self/task/{tid}/status").read_text().splitlines() if x.startswith("Cpus_allowed_list")
    )
    return placement.parse_cpus(line.split(":", 1)[1].strip())


def test_pinning_moves_threads_started_before_it_and_those_started_after():
    before = placement.allowed_cpus()
    one = min(before)
    stop = threading.Event()
    started_before = threading.Thread(target=stop.wait, daemon=True)
    started_before.start()
    try:
        assert placement.pin_from(str(one)) == {one}
        assert placement.allowed_cpus() == {one}
        assert _allowed_of(started_before.native_id) == {one}
        seen = []
        later = threading.Thread(target=lambda: seen.append(os.sched_getaffinity(0)))
        later.start()
        later.join()
        assert seen == [{one}]
    finally:
        placement.pin(before)
        stop.set()
        started_before.join()
    assert placement.allowed_cpus() == before
