"""The compiled flight loop (:mod:`auvsim.loop_kernel`) against the per-update loop of
:func:`auvsim.flight.fly`: the same bits, through a contact, and when it is not taken."""

from __future__ import annotations

import dataclasses
from collections import Counter
from types import SimpleNamespace
from typing import Any

import pytest

from auvsim import flight as fm
from auvsim import loop_kernel as lk
from auvsim.disturbances import RunDisturbance, draw, run_rng
from planner.uncertainty import Uncertainty

pytestmark = pytest.mark.skipif(not lk.AVAILABLE, reason="numba is not installed")

# scripts/flight_digests.py's path straight through cage_1: the hull meets the net at
# t = 11.95 s and stays in contact
THROUGH_CAGE_1 = SimpleNamespace(waypoints=[[20.0, 12.0, -20.0], [20.0, 38.0, -20.0]],
                                 inspection_waypoints=[])


def _fly(monkeypatch: pytest.MonkeyPatch, scenario: Any, plan: Any, time_limit: float,
         fast: bool, disturbance: Any = None) -> tuple[Any, Any, fm.FlightLog, Counter]:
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
        fl = fm.assemble(scenario, plan, time_limit=time_limit, compiled_hydrodynamics=True,
                         disturbance=disturbance)
        log = fm.fly(fl)
    return fl, fl.monitor.result(fl.data), log, returns


def test_the_compiled_loop_flies_a_contact_as_the_per_update_loop(monkeypatch, group_a):
    ref_fl, ref_res, ref_log, ref_ret = _fly(monkeypatch, group_a, THROUGH_CAGE_1, 13.0, False)
    fl, res, log, ret = _fly(monkeypatch, group_a, THROUGH_CAGE_1, 13.0, True)
    # taken: the compiled loop ran (quiet: ten seconds of mission per call until the
    # contact, then the contact handed to Python at the update and after the physics steps)
    assert not ref_ret and "fast" not in ref_log.stage_s
    assert ret[lk.RET_PROGRESS] == 1 and ret[lk.RET_MONITOR] >= 1 and ret[lk.RET_CONTACT] >= 1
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


def _same_flight(ref: tuple, got: tuple) -> None:
    ref_fl, ref_res, ref_log, _ = ref
    fl, res, log, _ = got
    assert repr(res) == repr(ref_res)
    assert (log.status, log.message, log.steps, log.updates, log.t_end) == (
        ref_log.status, ref_log.message, ref_log.steps, ref_log.updates, ref_log.t_end)
    a, b = ref_fl.recorder.arrays(), fl.recorder.arrays()
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].tobytes() == b[k].tobytes(), k


@pytest.mark.parametrize("k", [1, 10])
def test_an_envelope_run_flies_in_the_compiled_loop_as_in_the_per_update_loop(
        monkeypatch, group_a, group_a_plan, k):
    """Run 1 (turbulence, navigation error, start jitter) and run 10 (and a thruster
    fault from 34.6 s): the same bits, with the estimate's normals refilled on the way
    (2048 updates a block: 82 s at 25 Hz)."""
    d = draw(Uncertainty(), run_rng(0, k), 757.0)
    assert d.navigation() is not None and (d.fault is not None) == (k == 10)
    if d.fault is not None:
        assert d.fault.t_start < 100.0
    ref = _fly(monkeypatch, group_a, group_a_plan, 100.0, False, d)
    got = _fly(monkeypatch, group_a, group_a_plan, 100.0, True, d)
    assert not ref[3] and "fast" not in ref[2].stage_s
    assert got[3][lk.RET_NAV] == 1 and got[2].stage_s["fast"] > 0.0
    # the capability check once a second of turbulence stays in the loop where it passes
    assert got[3][lk.RET_GUIDANCE] < 30
    _same_flight(ref, got)
    # the estimate, not the truth, was flown: the same run without the navigation error
    # differs
    still = dataclasses.replace(d, uncertainty=dataclasses.replace(
        d.uncertainty, nav_sigma=0.0, nav_drift=0.0, heading_sigma_deg=0.0))
    other = _fly(monkeypatch, group_a, group_a_plan, 100.0, True, still)
    assert other[0].recorder.arrays()["qpos"].tobytes() != got[0].recorder.arrays()[
        "qpos"].tobytes()


def test_a_current_beyond_the_vehicle_ends_the_flight_the_same_in_the_compiled_loop(
        monkeypatch, group_a, group_a_plan):
    """0.8 m/s of mean current with turbulence (the vehicle stems about 0.58 m/s): the
    compiled capability check fails, Python takes the check over, and the flight ends
    as the per-update loop ends it."""
    u = Uncertainty()
    d = RunDisturbance(u, 0.8, 20.0, 7, 8, None, (0.0, 0.0, 0.0))
    ref = _fly(monkeypatch, group_a, group_a_plan, 200.0, False, d)
    got = _fly(monkeypatch, group_a, group_a_plan, 200.0, True, d)
    assert got[2].status == "current_exceeds_capability" and got[2].t_end < 200.0
    assert got[3][lk.RET_GUIDANCE] >= 2  # the failing checks went back to Python
    _same_flight(ref, got)


def test_the_compiled_loop_is_not_taken_where_it_does_not_cover(group_a, group_a_plan):
    fl = fm.assemble(group_a, group_a_plan, time_limit=1.0, compiled_hydrodynamics=True)
    assert fm._FastLoop.covers(fl) is lk  # the nominal flight
    # the Python stages: the per-update loop
    assert fm._FastLoop.covers(fm.assemble(group_a, group_a_plan, time_limit=1.0,
                                         compiled_hydrodynamics=False)) is None
    # an envelope run in a uniform profile: covered, its turbulent water the kernel's own
    d = draw(Uncertainty(), run_rng(0, 1), 760.0)
    fl = fm.assemble(group_a, group_a_plan, time_limit=1.0, compiled_hydrodynamics=True,
                     disturbance=d)
    assert fm._FastLoop(fl, lk).ok
    # turbulence over a power-law profile: the monitor's water comes from NumPy, so the
    # per-update loop
    layered = dataclasses.replace(group_a, current=dataclasses.replace(
        group_a.current, profile="power-law"))
    fl = fm.assemble(layered, group_a_plan, time_limit=1.0, compiled_hydrodynamics=True,
                     disturbance=d)
    assert fl.monitor._kernel.given_water and not fm._FastLoop(fl, lk).ok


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
