"""The compiled leg kernels (planner.legkernel) against the numpy reference, to the bit."""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import pytest

from planner import legframe
from planner.legframe import LegFrame, Obstacles, kernels, load_kernels
from planner.legs import plan_leg

pytestmark = pytest.mark.skipif(kernels() is None, reason="numba cannot compile here")


def _tight_box() -> tuple[Obstacles, np.ndarray, np.ndarray]:
    """Two cages in a box whose walls and seabed lie within the offset bound of the leg,
    so the absorption's wall branch (and its zero-direction cases) runs."""
    ob = Obstacles(np.array([[50.0, 50.0, -25.0], [65.0, 45.0, -20.0]]), np.array([10.0, 4.0]),
                   ("cage_1", "cage_2"), np.array([0.0, 38.0, -40.0]),
                   np.array([100.0, 62.0, -12.0]), 0.5)
    return ob, np.array([30.0, 50.0, -25.0]), np.array([75.0, 52.0, -22.0])


def _frames(mission_nodes: Callable[[str], np.ndarray],
            obstacles: Callable[[str], Obstacles]) -> list[tuple[LegFrame, LegFrame]]:
    """(compiled, reference) frame pairs: blocked legs of the built-in farms at 30, 3 and 2
    segments, and the tight box."""
    pairs = []
    for name in ("group-a", "group-b"):
        nodes, ob = mission_nodes(name), obstacles(name)
        blocked = [(a, b) for a, b in itertools.combinations(nodes, 2)
                   if LegFrame(a, b, ob, 30).pair_seg.size][:3]
        for (a, b), m in itertools.product(blocked, (30, 3, 2)):
            pairs.append((LegFrame(a, b, ob, m, compiled=True),
                          LegFrame(a, b, ob, m, compiled=False)))
    ob, a, b = _tight_box()
    pairs.append((LegFrame(a, b, ob, 30, compiled=True), LegFrame(a, b, ob, 30, compiled=False)))
    return pairs


def _swarm(f: LegFrame, rng: np.random.Generator, n: int = 40) -> np.ndarray:
    """Offsets inside, on and far outside the bounds, some nodes dead on circle centers."""
    X = rng.uniform(-2.0 * f.reach, 2.0 * f.reach, size=(n, f.dim))
    X[: n // 4] *= rng.uniform(0.0, 0.3, size=(n // 4, 1))  # near the axis: inside cages
    X[-1] = 0.0
    if f.cut.size:
        k = int(rng.integers(f.m - 1))
        X[0, 2 * k: 2 * k + 2] = f.circ_c[k, f.cut[0]]  # dead center of a circle
    return X


def test_maximum_and_minimum_pick_numpy_s_operand_on_signed_zeros() -> None:
    for a, b in itertools.product([-0.0, 0.0, 1.0, -1.0], repeat=2):
        k = kernels()
        for ours, ref in ((k._maximum(a, b), np.maximum(np.array([a]), b)[0]),  # type: ignore
                          (k._minimum(a, b), np.minimum(np.array([a]), b)[0])):  # type: ignore
            assert ours == ref and np.signbit(ours) == np.signbit(ref)


def test_compiled_absorption_cost_and_refinement_equal_the_numpy_reference(
        mission_nodes, obstacles) -> None:  # noqa: ANN001
    rng = np.random.default_rng(7)
    for fc, fp in _frames(mission_nodes, obstacles):
        assert fc.compiled and not fp.compiled
        X = _swarm(fc, rng)
        np.testing.assert_array_equal(fc.repair(X), fp.repair(X))
        Y = fp.repair(X)
        for Z in (X, Y):  # colliding and absorbed swarms; the archive the same too
            np.testing.assert_array_equal(fc.cost(Z), fp.cost(Z))
            assert fc.best_free_length == fp.best_free_length
            np.testing.assert_array_equal(fc.best_free, fp.best_free)  # type: ignore[arg-type]
        # 200 sweeps: most frames stop early (converged), 7: none does
        for x, extra, sweeps in ((Y[1], 0.0, 200), (Y[2], 0.05, 200), (X[3], 0.3, 7)):
            np.testing.assert_array_equal(fc.tighten(x, extra, sweeps),
                                          fp.tighten(x, extra, sweeps))


def test_a_planned_leg_is_the_same_compiled_or_not(obstacles, monkeypatch) -> None:  # noqa: ANN001
    ob = obstacles("group-a")
    A, B = np.array([5.0, 25.0, -20.0]), np.array([35.0, 26.0, -20.0])  # through cage_1
    legs = []
    for compiled in (True, False):
        monkeypatch.setattr(legframe, "COMPILED", compiled)
        legs.append(plan_leg(A, B, ob, seed=3, iters=15, pop_size=30))
    assert legs[0].optimized and legs[0].nfev == legs[1].nfev
    np.testing.assert_array_equal(legs[0].waypoints, legs[1].waypoints)
    np.testing.assert_array_equal(legs[0].history, legs[1].history)
    assert legs[0].raw_length == legs[1].raw_length


def test_without_the_kernels_a_frame_runs_the_numpy_reference(monkeypatch) -> None:  # noqa: ANN001
    ob, a, b = _tight_box()
    assert LegFrame(a, b, ob, 30).compiled and load_kernels() == 0.0  # loaded once
    monkeypatch.setattr(legframe, "kernels", lambda: None)
    assert not LegFrame(a, b, ob, 30, compiled=True).compiled
    assert not LegFrame(a, b, ob, 30).compiled
