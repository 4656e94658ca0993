"""A batch of flights of one mission, flown at once in threads: the same runs, faster.

:func:`simulate_batch` assembles one :class:`~auvsim.flight.Flight` per variant (the
keyword arguments of :func:`auvsim.runner.simulate`: a current, a disturbance, a seed, a
time limit), in order and in this thread, then flies them in a pool of ``threads``
threads and turns each into its ``(RunRecord, Trajectory)``. Each flight has its own
compiled model and ``MjData``; nothing is shared between them but the read-only code,
so every run is the same bits as :func:`~auvsim.runner.simulate` gives it alone (tested),
in any order and on any number of threads.

Threads pay only where the flight loop lets go of Python's lock: ``mj_step`` does, and so
does the compiled flight loop (:mod:`auvsim.flight`); a flight on the Python path holds it
for its guidance, control and monitor, so its threads take turns. The batch therefore asks
for compiled flights unless told otherwise (``compiled_hydrodynamics``; the same bits
either way). ``auvsim bench --suite sim`` measures the batch against a bare ``mj_step``
per core (``batch_over_bare_per_core``, ``batch_real_time_factor``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from auvsim.flight import Flight, FlightLog, assemble, fly
from auvsim.rundir import Trajectory
from planner.scenario import Scenario

__all__ = ["default_threads", "fly_batch", "simulate_batch"]

# the keywords of simulate() that assemble() takes; the rest go to fly()
_FLY_KEYS = ("wall_time_limit",)


def default_threads() -> int:
    """One thread per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def fly_batch(flights: Sequence[Flight], *, threads: int | None = None,
              wall_time_limit: float | None = None) -> list[FlightLog]:
    """Fly ``flights`` in a pool of ``threads`` (default: one per core); their logs in order.

    A flight that raises (e.g. the wall-clock limit) raises here once the others are done.
    """
    n = default_threads() if threads is None else int(threads)
    if n < 1:
        raise ValueError(f"threads must be at least 1, got {threads}")
    if not flights:
        return []
    with ThreadPoolExecutor(max_workers=min(n, len(flights))) as pool:
        futures = [pool.submit(fly, f, quiet=True, wall_time_limit=wall_time_limit)
                   for f in flights]
        return [fut.result() for fut in futures]


def simulate_batch(scenario: Scenario, plan: Any, variants: Sequence[Mapping[str, Any]], *,
                   threads: int | None = None, compiled_hydrodynamics: bool | None = True,
                   ) -> list[tuple[Any, Trajectory]]:
    """:func:`auvsim.runner.simulate` of ``plan`` once per variant, flown at once.

    ``variants``: the keyword arguments of each run (``current``, ``disturbance``,
    ``seed``, ``time_limit``, ``control_hz``, ...; ``wall_time_limit`` must be the same
    for all). Returns each run's ``(RunRecord, Trajectory)`` in the order given.
    """
    from auvsim.runner import finish_run

    walls = {v.get("wall_time_limit") for v in variants}
    if len(walls) > 1:
        raise ValueError("the variants of a batch must share one wall_time_limit")
    flights = []
    for v in variants:
        kw = {k: val for k, val in v.items() if k not in _FLY_KEYS and k != "quiet"}
        kw.setdefault("compiled_hydrodynamics", compiled_hydrodynamics)
        flights.append(assemble(scenario, plan, **kw))
    logs = fly_batch(flights, threads=threads,
                     wall_time_limit=next(iter(walls)) if walls else None)
    return [finish_run(f, log) for f, log in zip(flights, logs, strict=True)]
