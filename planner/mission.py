"""Plan a whole inspection mission: visiting order, legs, certification (Sec. II, IV-C, V).

:func:`plan_mission` turns a :class:`~planner.scenario.Scenario` into a certified
:class:`~planner.plan.Plan`: the shortest closed path found from the start G through both
inspection points of every cage and back, which keeps the required clearance from every
cage surface, the seabed and the workspace walls. It returns only certified plans and
raises :class:`~auvcommon.errors.NoCollisionFreePlanError` (exit code 3) otherwise.
The certificate comes from :mod:`planner.certify`, which shares no geometry code with
the planner; the plan's ``min_clearance_m`` is the planner's own exact measure
(``planner.geometry``), which must agree with the certifier's to ``CERTIFY_TOLERANCE``.

Randomness: one ``numpy.random.SeedSequence(seed)``; the order search draws from its
child ``(0,)`` and leg ``k`` from the child ``(1, k)`` alone, so the plan is the same for
any number of worker processes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from auvcommon.errors import NoCollisionFreePlanError, UserError
from planner.certify import CERTIFY_TOLERANCE, certify_path
from planner.geometry import (
    BOX_FACE_NAMES,
    detour_matrix,
    euclidean_matrix,
    segment_box_clearance,
    segment_sphere_clearance,
)
from planner.legframe import load_kernels
from planner.legs import LegTask, Obstacles, leg_seed, plan_legs
from planner.localsearch import improve_tour
from planner.plan import LegRecord, OrderInfo, Plan
from planner.scenario import Scenario, inspection_points
from planner.tour import (
    HELD_KARP_MAX_POINTS,
    SWAP_PSO_DEFAULTS,
    canonical_order,
    held_karp,
    lkh_order,
    same_length,
    swap_pso,
    tour_length,
)
from planner.vehicle import DEFAULT_CLEARANCE, SAFETY_MARGIN, VEHICLE_BOUNDING_RADIUS

__all__ = ["LEG_ALGORITHMS", "ORDER_COSTS", "ORDER_METHODS", "choose_order", "plan_mission"]

LEG_ALGORITHMS = ("de-pso", "ldiw-pso", "lcpso")
ORDER_METHODS = ("auto", "lkh", "swap-pso", "swap-pso+local", "held-karp")
ORDER_COSTS = ("obstacle-aware", "euclidean")

# Local-search kicks (segment-local double bridges, each kept only if the tour gets
# shorter) after 2-opt + Or-opt: on a 100-cage farm they took the tour from 1.031 to
# 1.019 of LKH-3's for about 0.9 s (docs/notes/issue-7.md).
LOCAL_SEARCH_KICKS = 200


def choose_order(
    D: np.ndarray,
    method: str = "auto",
    *,
    rng: np.random.Generator,
    cost: str = "obstacle-aware",
    params: Mapping[str, Any] | None = None,
    quiet: bool = True,
) -> tuple[np.ndarray, OrderInfo, list[float]]:
    """The visiting order for the cost matrix ``D`` ``(n + 1, n + 1)``, node 0 = G.

    ``"swap-pso"``: the paper's swap-operator PSO alone (Table 3 parameters unless
    ``params`` override them). ``"swap-pso+local"``: then 2-opt + Or-opt with
    :data:`LOCAL_SEARCH_KICKS` kicks (:func:`planner.localsearch.improve_tour`).
    ``"held-karp"``: the exact optimum (<= 12 points). ``"lkh"``: LKH-3
    (:func:`planner.tour.lkh_order`, on costs rounded to millimetres), then 2-opt + Or-opt
    on the exact costs (never longer). ``"auto"``: for <= 12 points Held-Karp (until
    issue 11 the swap PSO ran first and was replaced by Held-Karp whenever it was longer,
    so the order was Held-Karp's either way; the PSO's 2000 iterations took 0.76 s of a
    group-a plan, Held-Karp takes milliseconds); for more points ``"lkh"``.
    ``"swap-pso+local"`` is still checked against Held-Karp for <= 12 points (the
    record says whether it matched). Only the swap PSO draws from ``rng``. Returns the
    order (canonical direction), its record and the PSO's convergence curve (empty
    without the PSO).
    """
    if method not in ORDER_METHODS:
        raise UserError(f"unknown order method {method!r}; choose one of "
                        f"{', '.join(ORDER_METHODS)}")
    n = D.shape[0] - 1
    small = n <= HELD_KARP_MAX_POINTS
    if method == "held-karp" and not small:
        raise UserError(f"order method 'held-karp' handles at most {HELD_KARP_MAX_POINTS} "
                        f"inspection points, this scenario has {n}")
    pso_params: dict[str, Any] = {**SWAP_PSO_DEFAULTS, **(params or {})}
    history: list[float] = []
    pso_len = exact_len = None
    matched = None
    local = False
    if method == "held-karp" or (method == "auto" and small):
        exact = held_karp(D)
        order, used, exact_len = exact.order, "held-karp", exact.length
    elif method == "lkh" or (method == "auto" and not small):
        try:
            order = lkh_order(D)
        except ImportError as exc:
            raise UserError(f"order method 'lkh' needs the package elkai, which does not "
                            f"import ({exc}); reinstall auv-cage-inspection") from None
        order = improve_tour(order, D)
        used, local = "lkh", True
    else:
        pso = swap_pso(D, rng=rng, quiet=quiet, **pso_params)
        history = [float(v) for v in pso.history]
        order, used, pso_len = pso.order, "swap-pso", pso.length
        if method == "swap-pso+local":
            order = improve_tour(order, D, rng=rng, kicks=LOCAL_SEARCH_KICKS)
            used, local = "swap-pso+local", True
        if small and method == "swap-pso+local":
            exact_len = held_karp(D).length
            matched = same_length(tour_length(order, D), exact_len)
    order = canonical_order(order)
    info = OrderInfo(method=method, used=used, cost=cost, length_m=tour_length(order, D),
                     pso_length_m=pso_len, exact_length_m=exact_len, pso_matched_exact=matched,
                     local_search=local, pso_iterations=max(0, len(history) - 1))
    return order, info, history


def _free_tour_length(points: np.ndarray, order: np.ndarray) -> float:
    """The shortest tour ignoring the cages (Sec. V-A): exact up to 12 points, else the
    chosen order improved by local search on straight-line costs (an upper estimate)."""
    E = euclidean_matrix(points)
    if len(points) - 1 <= HELD_KARP_MAX_POINTS:
        return held_karp(E).length
    return tour_length(improve_tour(order, E), E)


def _path_clearance(waypoints: np.ndarray, scenario: Scenario) -> tuple[float, str]:
    """The planner's own exact clearance of a path (``planner.geometry``) and what it is
    to: the plan file's ``min_clearance_m``, checked against the independent certifier."""
    a, b = waypoints[:-1], waypoints[1:]
    cage = segment_sphere_clearance(a, b, scenario.centers, scenario.radii)
    box = segment_box_clearance(a, b, scenario.workspace.min, scenario.workspace.max)
    table = np.concatenate([cage, box], axis=1)
    names = [c.name for c in scenario.cages] + list(BOX_FACE_NAMES)
    flat = int(np.argmin(table))
    return float(table.flat[flat]), names[flat % table.shape[1]]


def _check_args(algorithm: str, seed: Any, clearance: float, workers: Any, cost: str) -> None:
    if algorithm not in LEG_ALGORITHMS:
        raise UserError(f"unknown algorithm {algorithm!r}; choose one of "
                        f"{', '.join(LEG_ALGORITHMS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise UserError(f"seed must be a non-negative integer, got {seed!r}")
    if not (isinstance(clearance, (int, float)) and math.isfinite(clearance)
            and clearance >= 0):
        raise UserError(f"margin must be a finite number >= 0 m, got {clearance!r}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise UserError(f"workers must be an integer >= 1, got {workers!r}")
    if cost not in ORDER_COSTS:
        raise UserError(f"unknown order cost {cost!r}; choose one of {', '.join(ORDER_COSTS)}")


def plan_mission(
    scenario: Scenario,
    algorithm: str = "de-pso",
    seed: int = 0,
    *,
    margin: float | None = None,
    order_method: str = "auto",
    order_cost: str = "obstacle-aware",
    order_params: Mapping[str, Any] | None = None,
    workers: int = 1,
    quiet: bool = True,
    **overrides: Any,
) -> Plan:
    """Plan, then certify, the inspection mission of ``scenario``.

    ``algorithm``: the legs' optimizer (``"de-pso"``, ``"ldiw-pso"``, ``"lcpso"``).
    ``margin``: the clearance (m) every segment must keep from every cage surface, the
    seabed and the workspace walls; default :data:`~planner.vehicle.DEFAULT_CLEARANCE`
    (the vehicle's bounding radius 0.389 m + 0.5 m). ``order_method``: see
    :func:`choose_order`; ``order_cost``: the order's leg costs, the exact one-sphere
    detour over the inflated cages (``"obstacle-aware"``) or the straight-line distance
    of the paper's Sec. V-A (``"euclidean"``). ``workers`` > 1 plans the blocked legs in
    that many spawned processes (same result; a script that calls this must guard its
    entry point with ``if __name__ == "__main__":``). ``overrides`` go to
    :func:`planner.legs.plan_leg` (``n_segments``, ``pop_size``, ``iters``,
    ``attempts``, ``refine``, ``simplify``, ``init``, and optimizer parameters such as
    ``c1``, ``F``, ``CR``).

    ``timings``: wall seconds of the order, the legs, the certificate and the whole plan
    (``total_s``), its CPU seconds, and ``kernel_load_s``: the one-off load of the
    compiled leg kernels in this process (numba's import and its cache, about a second;
    0 once loaded), done before the clock starts, like an import, so that ``total_s`` is
    the planning itself (with ``workers`` > 1 the worker processes load them, inside
    ``legs_s``).
    """
    one_process = isinstance(workers, (int, np.integer)) and workers == 1
    kernel_load_s = load_kernels() if one_process else 0.0
    t_start = time.perf_counter()
    cpu_start = time.process_time()
    clearance = DEFAULT_CLEARANCE if margin is None else margin
    _check_args(algorithm, seed, clearance, workers, order_cost)
    seed = int(seed)
    points = inspection_points(scenario)
    labels = ["G"] + [p.label for p in points]
    nodes = np.array([scenario.start] + [p.position for p in points], dtype=float)
    obstacles = Obstacles.from_scenario(scenario, float(clearance))
    for label, p in zip(labels, nodes, strict=True):
        problem = obstacles.point_problem(p)
        if problem:
            what = "the start G" if label == "G" else f"inspection point {label}"
            raise NoCollisionFreePlanError(
                f"{what} {problem}; no plan can keep that clearance (use a smaller --margin)"
            )

    root = np.random.SeedSequence(seed)
    rng_order = np.random.default_rng(leg_seed(root, 0))
    legs_root = leg_seed(root, 1)

    t0 = time.perf_counter()
    if order_cost == "obstacle-aware":
        D = detour_matrix(nodes, obstacles.centers, obstacles.inflated)
    else:
        D = euclidean_matrix(nodes)
    order, info, order_history = choose_order(D, order_method, rng=rng_order, cost=order_cost,
                                              params=order_params, quiet=quiet)
    free_len = _free_tour_length(nodes, order)
    t_order = time.perf_counter() - t0

    tour = np.concatenate([[0], order, [0]]).astype(int)
    tasks = [LegTask(k, nodes[a], nodes[b], leg_seed(legs_root, k))
             for k, (a, b) in enumerate(zip(tour[:-1], tour[1:], strict=True))]
    t0 = time.perf_counter()
    try:
        results = plan_legs(tasks, obstacles, workers=int(workers), quiet=quiet,
                            algorithm=algorithm, **overrides)
    except NoCollisionFreePlanError as exc:
        raise NoCollisionFreePlanError(f"{scenario.name}: {exc}") from None
    t_legs = time.perf_counter() - t0

    waypoints = [nodes[0]]
    inspection_idx = []
    records = []
    for k, (res, (a, b)) in enumerate(zip(results, zip(tour[:-1], tour[1:], strict=True),
                                          strict=True)):
        first = len(waypoints) - 1
        waypoints.extend(res.waypoints[1:])
        last = len(waypoints) - 1
        if b != 0:
            inspection_idx.append(last)
        records.append(LegRecord(
            index=k, start=labels[a], end=labels[b],
            start_point=tuple(float(v) for v in nodes[a]),  # type: ignore[arg-type]
            end_point=tuple(float(v) for v in nodes[b]),  # type: ignore[arg-type]
            first_waypoint=first, last_waypoint=last, length_m=res.length,
            lower_bound_m=res.lower_bound, straight_length_m=res.straight_length,
            optimized=res.optimized, raw_length_m=res.raw_length,
            raw_collision_free=res.raw_feasible, nfev=res.nfev,
            attempts=res.attempts, time_s=res.time_s,
        ))
    wp = np.array(waypoints)
    wp[-1] = nodes[0]  # exactly G again

    t0 = time.perf_counter()
    cert = certify_path(wp, scenario, required_clearance=float(clearance))
    t_cert = time.perf_counter() - t0
    if not cert.ok:
        raise NoCollisionFreePlanError(f"{scenario.name}: the planned path failed "
                                       f"certification: {cert.summary()}")
    own_clearance, own_nearest = _path_clearance(wp, scenario)
    if abs(own_clearance - cert.min_clearance_m) > CERTIFY_TOLERANCE:
        raise RuntimeError(  # two exact computations disagree: a bug in one of them
            f"{scenario.name}: the planner measures a clearance of {own_clearance!r} m "
            f"({own_nearest}), the certifier {cert.min_clearance_m!r} m "
            f"({cert.nearest_obstacle})")
    length = float(np.linalg.norm(np.diff(wp, axis=0), axis=1).sum())
    settings = {
        "clearance_m": float(clearance),
        "vehicle_bounding_radius_m": VEHICLE_BOUNDING_RADIUS,
        "safety_margin_m": SAFETY_MARGIN if margin is None else None,
        "order_method": order_method,
        "order_cost": order_cost,
        "order_params": dict(order_params or {}),
        "leg_overrides": {k: v for k, v in sorted(overrides.items())},
    }
    history = {
        "order": order_history,
        "legs": [None if not r.optimized else [float(v) for v in r.history] for r in results],
    }
    timings = {
        "order_s": t_order,
        "legs_s": t_legs,
        "certify_s": t_cert,
        "total_s": time.perf_counter() - t_start,
        "cpu_s": time.process_time() - cpu_start,
        "kernel_load_s": kernel_load_s,
        "workers": int(workers),
    }
    return Plan(
        scenario=scenario.name,
        waypoints=wp,
        inspection_waypoints=tuple(inspection_idx),
        length_m=length,
        min_clearance_m=own_clearance,
        algorithm=algorithm,
        seed=seed,
        order=tuple(labels[i] for i in order),
        legs=tuple(records),
        margin_m=float(clearance),
        nearest_obstacle=own_nearest,
        free_tour_length_m=float(free_len),
        lower_bound_m=float(sum(r.lower_bound for r in results)),
        order_info=info,
        scenario_source=scenario.source,
        settings=settings,
        history=history,
        timings=timings,
    )
