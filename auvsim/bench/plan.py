"""Suite ``plan``: how long the full plan of a built-in farm takes on one core (issue 11).

``plan_mission(scenario, "de-pso", seed)`` with the defaults of ``auvsim plan`` (one
worker: the order, every leg and the certificate in this process) for group-a and
group-b, ``REPEATS`` times each (once in ``--quick``, group-a only, the plan the sim
suite flies). The figures are the plan's own ``timings`` (``total_s``, as in plan.json,
and its parts); the JSON keys ``plan_total_s`` (group-a, median over the repeats) and
``plan_total_s_group_b`` are the issue's figures. Process start-up and imports are not
in ``total_s``, nor is the one-off load of the compiled leg kernels (numba and its
cache, ``timings.kernel_load_s``; shown as "kernel load s": the first plan of the
process pays it, JSON ``kernel_load_s``); every repeat after the first runs in a
process that has planned once.
Outside ``--quick`` one more group-a plan runs with the paper's whole budget (Table 5's
400 leg iterations, the swap PSO order of Table 3): ``paper_budget`` and
``plan_total_over_paper_budget``, two measurements of this run under the same load.
"""

from __future__ import annotations

from typing import Any

from auvsim.bench.common import BenchContext, SuiteResult, Table, fmt, median, require

NAME = "plan"
REPEATS = 3
SCENARIOS = ("group-a", "group-b")
PARTS = ("order_s", "legs_s", "certify_s", "total_s", "cpu_s")


def run(ctx: BenchContext) -> SuiteResult:
    """Plan the built-in farms and report their timings."""
    mission = require("planner.mission", "the plan suite")
    from auvsim.bench.sim import group_a_plan
    from planner.scenario import load_scenario

    names = SCENARIOS[:1] if ctx.quick else SCENARIOS
    repeats = 1 if ctx.quick else REPEATS
    t = Table(f"Plan time on one core (de-pso, seed {ctx.seed}, 1 worker; median of "
              f"{repeats})", ["scenario", "order s", "legs s", "certify s", "total s",
                              "CPU s", "first total s", "kernel load s", "length m",
                              "certified"])
    rows: list[dict[str, Any]] = []
    for name in names:
        ctx.log(f"plan: {name} x {repeats}")
        timings = []
        plan = None
        for k in range(repeats):
            if name == "group-a" and k == 0:
                plan = group_a_plan(ctx)  # the sim suite's plan when it ran first
            else:
                plan = mission.plan_mission(load_scenario(name), "de-pso", ctx.seed)
            timings.append(plan.timings)
        assert plan is not None
        row: dict[str, Any] = {p: median([tim[p] for tim in timings]) for p in PARTS}
        load = sum(float(tim.get("kernel_load_s", 0.0)) for tim in timings)
        row.update(scenario=name, first_total_s=timings[0]["total_s"], repeats=repeats,
                   kernel_load_s=load,
                   length_m=plan.length_m, min_clearance_m=plan.min_clearance_m,
                   certified=True)  # plan_mission returns certified plans only
        rows.append(row)
        t.add(name, fmt(row["order_s"], 3), fmt(row["legs_s"], 3), fmt(row["certify_s"], 3),
              fmt(row["total_s"], 3), fmt(row["cpu_s"], 3), fmt(row["first_total_s"], 3),
              fmt(load, 3), fmt(row["length_m"], 6), "yes")
    data: dict[str, Any] = {"rows": rows, "seed": ctx.seed, "repeats": repeats,
                            "plan_total_s": rows[0]["total_s"]}
    if len(rows) > 1:
        data["plan_total_s_group_b"] = rows[1]["total_s"]
    if not ctx.quick:
        # The paper's full budget in the same run: Table 5's 400 leg iterations and the
        # swap PSO order (Table 3), what `auto` ran for group-a before issue 11.
        ctx.log("plan: group-a with Table 5 legs and the swap PSO order")
        ref = mission.plan_mission(load_scenario("group-a"), "de-pso", ctx.seed, iters=400,
                                   order_method="swap-pso")
        tim = ref.timings
        data["paper_budget"] = {p: tim[p] for p in PARTS} | {"length_m": ref.length_m}
        data["plan_total_over_paper_budget"] = rows[0]["total_s"] / tim["total_s"]
        t.add("group-a, --iters 400 --order-method swap-pso", fmt(tim["order_s"], 3),
              fmt(tim["legs_s"], 3), fmt(tim["certify_s"], 3), fmt(tim["total_s"], 3),
              fmt(tim["cpu_s"], 3), fmt(tim["total_s"], 3),
              fmt(float(tim.get("kernel_load_s", 0.0)), 3), fmt(ref.length_m, 6), "yes")
    return SuiteResult(NAME, tables=[t], data=data)
