"""The compiled flight loop (:mod:`auvsim.loop_kernel`) against the per-update loop of
:func:`auvsim.flight.fly`: the same bits, through a contact, and when it is not taken."""

from __future__ import annotations

from collections import Counter
from types import SimpleNamespace
from typing import Any

import pytest

from auvsim import flight as fm
from auvsim import loop_kernel as lk
from auvsim.disturbances import draw, run_rng
from planner.uncertainty import Uncertainty

pytestmark = pytest.mark.skipif(not lk.AVAILABLE, reason="numba is not installed")

# scripts/flight_digests.py's path straight through cage_1: the hull meets the net at
# t = 11.95 s and stays in contact
THROUGH_CAGE_1 = SimpleNamespace(waypoints=[[20.0, 12.0, -20.0], [20.0, 38.0, -20.0]],
                                 inspection_waypoints=[])


def _fly(monkeypatch: pytest.MonkeyPatch, scenario: Any, plan: Any, time_limit: float,
         fast: bool) -> tuple[Any, Any, fm.FlightLog, Counter]:
    returns: Counter = Counter()
    run = fm._FastLoop.run

    def counted(self: fm._FastLoop, *args: Any) -> int:
        code = run(self, *args)
        returns[code] += 1
        return code

    with monkeypatch.context() as mp:
        mp.setattr(fm._FastLoop, "run", counted)
        if not fast:
            mp.setattr(fm._FastLoop, "covers", staticmethod(lambda flight: None))
        fl = fm.assemble(scenario, plan, time_limit=time_limit, compiled_hydrodynamics=True)
        log = fm.fly(fl)
    return fl, fl.monitor.result(fl.data), log, returns


def test_the_compiled_loop_flies_a_contact_as_the_per_update_loop(monkeypatch, group_a):
    ref_fl, ref_res, ref_log, ref_ret = _fly(monkeypatch, group_a, THROUGH_CAGE_1, 13.0, False)
    fl, res, log, ret = _fly(monkeypatch, group_a, THROUGH_CAGE_1, 13.0, True)
    # taken: the compiled loop ran (a second of mission per call until the contact, then
    # the contact handed to Python at the update and after the physics steps)
    assert not ref_ret and "fast" not in ref_log.stage_s
    assert ret[lk.RET_PROGRESS] >= 10 and ret[lk.RET_MONITOR] >= 1 and ret[lk.RET_CONTACT] >= 1
    assert log.stage_s["fast"] > 0.0
    # the contact is caught, once, the same
    assert ref_res.contacts == res.contacts == 1
    assert repr(res) == repr(ref_res)
    assert (log.status, log.message, log.steps, log.updates, log.t_end) == (
        ref_log.status, ref_log.message, ref_log.steps, ref_log.updates, ref_log.t_end)
    a, b = ref_fl.recorder.arrays(), fl.recorder.arrays()
    assert a.keys() == b.keys() and len(b["t"]) == 261
    for k in a:
        assert a[k].tobytes() == b[k].tobytes(), k


def test_the_compiled_loop_is_not_taken_where_it_does_not_cover(group_a, group_a_plan):
    fl = fm.assemble(group_a, group_a_plan, time_limit=1.0, compiled_hydrodynamics=True)
    assert fm._FastLoop.covers(fl) is lk  # the nominal flight
    # the Python stages, a navigation estimate (and its turbulent water): the per-update loop
    assert fm._FastLoop.covers(fm.assemble(group_a, group_a_plan, time_limit=1.0,
                                         compiled_hydrodynamics=False)) is None
    d = draw(Uncertainty(), run_rng(0, 1), 760.0)
    assert d.navigation is not None
    assert fm._FastLoop.covers(fm.assemble(group_a, group_a_plan, time_limit=1.0,
                                         compiled_hydrodynamics=True, disturbance=d)) is None


def test_the_compiled_loop_releases_the_gil():
    assert lk.run.targetoptions["nogil"] is True


def test_flights_in_threads_are_the_flights_alone(group_a, group_a_plan):
    """The compiled loop runs without the GIL: two flights at once, each as alone."""
    from concurrent.futures import ThreadPoolExecutor

    def one(current: tuple[float, float, float]) -> dict[str, bytes]:
        fl = fm.assemble(group_a, group_a_plan, time_limit=3.0, current=current,
                         compiled_hydrodynamics=True)
        assert fm._FastLoop.covers(fl) is lk
        log = fm.fly(fl)
        assert log.stage_s["fast"] > 0.0
        return {k: v.tobytes() for k, v in fl.recorder.arrays().items()}

    currents = [(0.0, 0.0, 0.0), (0.3, 0.1, 0.0)]
    alone = [one(c) for c in currents]
    with ThreadPoolExecutor(2) as pool:
        together = list(pool.map(one, currents))
    assert together == alone and alone[0] != alone[1]
