"""A batch of flights (auvsim.batch): each run the same bits as flown alone."""

from __future__ import annotations

import os
from types import SimpleNamespace
from typing import Any

os.environ.setdefault("MUJOCO_GL", "disable")

import numpy as np
import pytest

from auvsim.batch import fly_batch, simulate_batch
from auvsim.disturbances import draw, run_rng
from auvsim.rundir import WALL_CLOCK_KEYS
from auvsim.runner import simulate
from planner.uncertainty import Uncertainty

THROUGH_CAGE_1 = SimpleNamespace(waypoints=[[20.0, 12.0, -20.0], [20.0, 38.0, -20.0]],
                                 inspection_waypoints=[])


def _same_run(a: tuple[Any, Any], b: tuple[Any, Any]) -> None:
    (ra, ta), (rb, tb) = a, b
    ja = {k: v for k, v in ra.to_json().items() if k not in WALL_CLOCK_KEYS}
    jb = {k: v for k, v in rb.to_json().items() if k not in WALL_CLOCK_KEYS}
    assert ja == jb
    for k, v in vars(ta).items():
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(v, getattr(tb, k), err_msg=k)


def test_a_batch_is_each_run_flown_alone(group_a, group_a_plan) -> None:
    """Three runs of one mission (still water, a cross current, an envelope run with
    turbulence, navigation error and a fault) on two threads, against each alone."""
    variants = [
        {"time_limit": 6.0},
        {"time_limit": 6.0, "current": (0.2, -0.15, 0.0)},
        {"time_limit": 6.0, "seed": 3,
         "disturbance": draw(Uncertainty(), run_rng(0, 2), 760.0)},
    ]
    batch = simulate_batch(group_a, group_a_plan, variants, threads=2)
    assert len(batch) == 3
    alone = [simulate(group_a, group_a_plan, compiled_hydrodynamics=True, **v)
             for v in variants]
    for a, b in zip(batch, alone, strict=True):
        _same_run(a, b)
    # the runs differ from each other (the variants reached the flights)
    assert not np.array_equal(batch[0][1].qpos, batch[1][1].qpos)
    assert batch[2][0].to_json()["disturbance"] == variants[2]["disturbance"].to_json()


def test_a_through_cage_plan_is_caught_in_a_batch(group_a) -> None:
    runs = simulate_batch(group_a, THROUGH_CAGE_1,
                          [{"time_limit": 40.0}, {"time_limit": 40.0, "current": (0.1, 0, 0)}],
                          threads=2)
    for record, _ in runs:
        assert record.contacts > 0
        assert record.to_json()["min_clearance_m"] <= 0.0
    _same_run(runs[0], simulate(group_a, THROUGH_CAGE_1, time_limit=40.0,
                                compiled_hydrodynamics=True))


def test_batch_arguments_are_checked(group_a, group_a_plan) -> None:
    with pytest.raises(ValueError, match="threads must be at least 1"):
        fly_batch([object()], threads=0)  # type: ignore[list-item]
    assert fly_batch([], threads=2) == []
    with pytest.raises(ValueError, match="share one wall_time_limit"):
        simulate_batch(group_a, group_a_plan,
                       [{"wall_time_limit": 5.0}, {"wall_time_limit": 6.0}])
