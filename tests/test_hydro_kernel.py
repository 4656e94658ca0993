"""The compiled hydrodynamics (:mod:`auvsim.hydro_kernel`) against the Python reference.

The kernel must give the reference's forces bit for bit in every branch (deep, at the
surface, in the air; every current profile; turbulence off, on and past its grid), act only
on an ``MjData`` armed for the coming step, and forget an ``MjData`` once it is freed.
"""

from __future__ import annotations

import gc

import mujoco
import numpy as np
import pytest

from auvcommon.current import CurrentField
from auvsim import hydro_kernel as hk
from auvsim.disturbances import TurbulentCurrent
from auvsim.hydro import Hydrodynamics
from auvsim.vehicle import load_model

pytestmark = pytest.mark.skipif(not hk.AVAILABLE, reason="numba is not installed")

V = np.array([0.3, -0.2, 0.05])
CURRENTS = {
    "still": CurrentField.still(),
    "uniform": CurrentField.uniform(V, seabed_z=-10.0),
    "power-law": CurrentField(V, "power-law", 0.2, seabed_z=-10.0, surface_z=0.0),
    "table": CurrentField(V, "table", depths=(0.0, 2.0, 6.0), factors=(1.0, 0.7, 0.2),
                          seabed_z=-10.0),
    "turbulent": TurbulentCurrent.around(
        CurrentField(V, "power-law", seabed_z=-10.0),
        np.random.default_rng(3).normal(0.0, 0.1, (50, 3)), step=0.1, t0=0.5),
}


def _hydro(current: CurrentField, **kw):  # noqa: ANN202
    model = load_model("scene.xml")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    return model, data, Hydrodynamics(model, model.body("bluerov2").id, current=current, **kw)


@pytest.mark.parametrize("name", list(CURRENTS))
def test_compiled_forces_are_the_reference_bit_for_bit(name: str) -> None:
    """Random states from 6 m deep to 0.5 m above the surface, times before, on and after
    the turbulence grid: the six forces are identical to the last bit."""
    _, data, hydro = _hydro(CURRENTS[name])
    P = hk.pack(hydro)
    assert P is not None
    rng = np.random.default_rng(11)
    out = np.empty(6)
    branches = set()
    for _ in range(400):
        q = np.concatenate([rng.uniform(-2, 2, 2), [rng.uniform(-6.0, 0.5)],
                            rng.normal(size=4)])
        q[3:] /= np.linalg.norm(q[3:])
        v = rng.normal(0.0, 0.8, 6)
        act = rng.uniform(-40.0, 50.0, 8)
        xb, xf = rng.normal(0.0, 5.0, 3), rng.normal(0.0, 5.0, 3)
        t = float(rng.uniform(-1.0, 7.0))
        data.time = t
        want = hydro._generalized(q.tolist(), v.tolist(), act.tolist(), (xb + xf).tolist(),
                                  data)
        hk.forces(P, q, v, act, xb, xf, t, out)
        assert out.tolist() == list(want)
        branches.add(hydro._fraction(q.tolist()) < 1.0)
    assert branches == {True, False}  # both the submerged and the surface branches ran


def test_a_flight_steps_the_same_either_way() -> None:
    """Ten seconds with thrust in a turbulent current: compiled and Python give the same
    state, bit for bit."""
    states = []
    for compiled in (True, False):
        _, data, hydro = _hydro(CURRENTS["turbulent"], compiled=compiled)
        data.qpos[2] = -3.0
        data.ctrl[:] = np.linspace(-20.0, 30.0, 8)
        hydro.step(data, 1000)
        assert (hydro._bound[2] is not None) == compiled
        states.append(np.concatenate([data.qpos, data.qvel, data.act]))
    assert np.array_equal(states[0], states[1])
    assert states[0][2] > -3.0  # it moved (positively buoyant, thrust on)


def test_the_kernel_acts_only_on_an_armed_step() -> None:
    """``mj_step`` outside :meth:`Hydrodynamics.step` applies no hydrodynamic force."""
    model, data, hydro = _hydro(CURRENTS["uniform"])
    data.qpos[2] = -3.0
    hydro.step(data, 1)
    assert np.any(data.qfrc_applied[:6] != 0.0)
    data.qfrc_applied[:] = 0.0
    mujoco.mj_step(model, data)  # not armed
    assert not np.any(data.qfrc_applied)


def test_coriolis_runs_the_python_path() -> None:
    _, data, hydro = _hydro(CURRENTS["uniform"], coriolis=True)
    assert hk.pack(hydro) is None
    hydro.step(data, 2)
    assert hydro._bound[2] is None


def test_a_freed_data_is_forgotten() -> None:
    model, data, hydro = _hydro(CURRENTS["still"])
    hydro.step(data, 1)
    binding = hydro._bound[2]
    assert binding.bound
    hydro._bound = None
    del data
    gc.collect()
    assert not binding.bound  # a new MjData at the same address is never taken for it
    fresh = mujoco.MjData(model)
    mujoco.mj_step(model, fresh)
    assert not np.any(fresh.qfrc_applied)


def test_a_replaced_passive_callback_falls_back_to_the_python_path() -> None:
    """Other code may install its own passive callback: the forces still apply (Python)."""
    _, data, hydro = _hydro(CURRENTS["uniform"])
    _, ref, ref_hydro = _hydro(CURRENTS["uniform"], compiled=False)
    for d in (data, ref):
        d.qpos[2] = -3.0
    hydro.step(data, 5)
    own = mujoco.get_mjcb_passive()
    mujoco.set_mjcb_passive(None)
    try:
        assert not hk.active()
        hydro.step(data, 5)
    finally:
        mujoco.set_mjcb_passive(own)
    assert hk.active()
    ref_hydro.step(ref, 10)
    assert np.array_equal(data.qpos, ref.qpos) and np.array_equal(data.qvel, ref.qvel)


def test_auto_compiles_for_long_flights_or_once_the_kernel_is_loaded(monkeypatch) -> None:  # noqa: ANN001
    from auvsim.flight import COMPILED_MIN_STEPS, use_compiled_hydrodynamics

    assert use_compiled_hydrodynamics(True, 1.0) and not use_compiled_hydrodynamics(False, 1e9)
    assert use_compiled_hydrodynamics(None, 10.0)  # this process has loaded the kernel
    monkeypatch.delitem(__import__("sys").modules, "auvsim.hydro_kernel")
    assert not use_compiled_hydrodynamics(None, COMPILED_MIN_STEPS - 1)
    assert use_compiled_hydrodynamics(None, COMPILED_MIN_STEPS)


def test_an_envelope_worker_compiles_when_its_runs_pay_for_it() -> None:
    """The envelope's rule: the runs one worker flies, in physics steps, against the
    compiled flight's break-even (1 run of 760 s is 76 000 steps: enough alone; runs of
    10 s, 1 000 steps each, from the 20th on)."""
    import json
    from pathlib import Path
    from types import SimpleNamespace

    from auvsim.envelope.core import compiled_for
    from auvsim.flight import COMPILED_MIN_STEPS

    full = SimpleNamespace(time_limit_s=None, nominal_duration_s=760.0)
    short = SimpleNamespace(time_limit_s=10.0, nominal_duration_s=760.0)
    assert compiled_for(full, 1)
    assert COMPILED_MIN_STEPS == 20_000
    assert not compiled_for(short, 19) and compiled_for(short, 20)
    # the threshold sits above the break-even measured by scripts/kernel_cost.py
    cost = json.loads((Path(__file__).parents[1] / "docs/results/fast-flight/kernel_cost.json"
                       ).read_text(encoding="utf-8"))
    assert cost["flight"]["breakeven_steps"] < COMPILED_MIN_STEPS
