"""CPU placement of a PaaS process: `paas --cpus LIST COMMAND` or `PAAS_CPUS=LIST` (Linux CPU affinity).

Why: on a small VM whose idle vCPUs halt, every hop of a query that wakes a thread on another, halted vCPU
pays for that vCPU's wake-up. A router and a planner that share one CPU hand the query and the reply to
each other on a CPU that is awake (`paas bench planner --round-trip-only` measures the placements side by side;
docs/planner-performance.md, "Placement"). compose.yaml passes `PAAS_CPUS_ROUTER` / `PAAS_CPUS_PLANNER`
to those services as their `PAAS_CPUS`; empty (the default) leaves the placement to the scheduler.

LIST is the kernel's cpu-list syntax: `0`, `0-1`, `0,2-3`. It must name CPUs this process may run on
(`os.sched_getaffinity`); anything else is a configuration error at start-up. Every thread of the
process is moved (threads started before, e.g. a BLAS pool, as well as those started after: they
inherit it).
"""

from __future__ import annotations

import os
from pathlib import Path

from paas.config import ConfigError

CPUS_ENV = "PAAS_CPUS"


def parse_cpus(text: str) -> frozenset[int]:
    """`0`, `0-1`, `0,2-3` -> the CPU numbers; empty -> empty (no placement). Raises ValueError."""
    cpus: set[int] = set()
    for part in (p.strip() for p in text.split(",")):
        if not part:
            if text.strip():
                raise ValueError(f"{text!r}: an empty item in the CPU list")
            continue
        low, sep, high = part.partition("-")
        try:
            first, last = int(low), int(high if sep else low)
        except ValueError:
            raise ValueError(f"{text!r}: {part!r} is not a CPU number or range like 0-3") from None
        if first < 0 or last < first:
            raise ValueError(f"{text!r}: {part!r} is not a range of CPU numbers >= 0")
        cpus.update(range(first, last + 1))
    return frozenset(cpus)


def allowed_cpus() -> frozenset[int]:
    """The CPUs this process may run on now."""
    return frozenset(os.sched_getaffinity(0))


def pin(cpus: frozenset[int]) -> None:
    """Move every thread of this process onto `cpus` (OSError when the kernel refuses them all)."""
    tasks = Path("/proc/self/task")
    tids = [int(t.name) for t in tasks.iterdir()] if tasks.is_dir() else [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, cpus)
        except ProcessLookupError:  # a thread that ended meanwhile
            continue


def pin_from(text: str | None, *, where: str = CPUS_ENV) -> frozenset[int] | None:
    """Apply a cpu list given as text (None or empty: leave the placement alone); returns the CPUs pinned."""
    if text is None or not text.strip():
        return None
    try:
        cpus = parse_cpus(text)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    allowed = allowed_cpus()
    if not cpus <= allowed:
        raise ConfigError(
            f"{where}: CPUs {sorted(cpus)} are not a subset of the CPUs this process may run on {sorted(allowed)}"
        )
    pin(cpus)
    return cpus
