"""Where the measurements stand against the issues' targets (issues 7, 11 and 12).

Each target is checked against figures the suites measured in this run; a target whose
suite did not run (or could not) is reported as not measured. The thresholds are the
issue's, not measurements.
"""

from __future__ import annotations

import math
from typing import Any

from auvsim.bench.common import BenchContext, SuiteResult, Table, fmt

__all__ = ["targets_table"]


def _ok(v: Any) -> bool:
    return v is not None and isinstance(v, (int, float)) and math.isfinite(v)


def targets_table(results: list[SuiteResult], ctx: BenchContext) -> Table:
    """One row per target: what it asks, what was measured, whether it is met."""
    by = {r.name: r for r in results if r.status == "ok"}
    t = Table("Targets (issues 7, 11, 12) against this run's measurements",
              ["target", "measured", "met"])

    legs = by.get("legs")
    if legs is not None:
        s = legs.data["summary"]
        med = s["de-pso"]["median_length_over_ref"]
        t.add("leg length within 0.5 % of the best-known reference (median)",
              f"median DE-PSO / reference = {fmt(med, 5)}",
              "yes" if _ok(med) and med <= 1.005 else "no")
        cmp = s.get("depso_shorter_than_ompl")
        if cmp is not None:
            b = cmp["budget_s"]
            o = s[f"ompl_{b:g}s"]
            d = s["de-pso"]
            shorter = _ok(d["median_length_over_ref"]) and _ok(o["median_length_over_ref"]) \
                and d["median_length_over_ref"] < o["median_length_over_ref"]
            faster = _ok(cmp["median_time_ratio"]) and cmp["median_time_ratio"] < 1.0
            t.add(f"shorter than OMPL InformedRRT* at {b:g} s while taking less time",
                  f"median length/ref {fmt(d['median_length_over_ref'], 5)} vs "
                  f"{fmt(o['median_length_over_ref'], 5)}; shorter on {cmp['shorter']}/"
                  f"{cmp['of']} legs; time ratio {fmt(cmp['median_time_ratio'], 3)}",
                  "yes" if shorter and faster else "no")
        else:
            t.add("shorter than OMPL InformedRRT* at 5 s while taking less time",
                  "not measured (ompl not installed)", "-")
    else:
        t.add("leg length within 0.5 % of the reference; shorter and faster than OMPL",
              "not measured (legs suite not run)", "-")

    plan = ctx.cache.get(f"plan:group-a:{ctx.seed}")
    if plan is not None:
        tim = plan.timings
        t.add("full group-a plan (auvsim plan defaults) under 2 s on one core",
              f"{fmt(tim.get('total_s'), 3)} s wall, {fmt(tim.get('cpu_s'), 3)} s CPU "
              f"({tim.get('workers')} worker)",
              "yes" if _ok(tim.get("cpu_s")) and tim["cpu_s"] < 2.0
              and tim.get("workers") == 1 else "no")
    else:
        t.add("full group-a plan under 2 s on one core", "not measured", "-")

    planned = by.get("plan")
    if planned is not None:
        d = planned.data
        b = d.get("plan_total_s_group_b")
        t.add("full group-a plan <= 1 s on one core (issue 11; plan.json timings.total_s)",
              f"{fmt(d['plan_total_s'], 3)} s (median of {d['repeats']})"
              + ("" if b is None else f"; group-b {fmt(b, 3)} s"),
              "yes" if _ok(d["plan_total_s"]) and d["plan_total_s"] <= 1.0 else "no")
    else:
        t.add("full group-a plan <= 1 s on one core (issue 11)",
              "not measured (plan suite not run)", "-")

    sim = by.get("sim")
    if sim is not None:
        d = sim.data
        t.add("mission loop >= 50 % of bare mj_step speed",
              f"{fmt(100 * d['loop_over_bare'], 3)} %",
              "yes" if d["loop_over_bare"] >= 0.5 else "no")
        part = " (first 60 s only, --quick)" if d["time_limit_s"] else ""
        t.add("group-a mission >= 100x real time without video",
              f"{fmt(d['real_time_factor'], 4)}x{part}",
              "yes" if d["real_time_factor"] >= 100 else "no")
    else:
        t.add("mission loop >= 50 % of bare mj_step; >= 100x real time", "not measured", "-")

    scale = by.get("scale")
    rows = [] if scale is None else [r for r in scale.data["rows"] if r["cages"] == 100]
    if rows and scale is not None:
        r = rows[0]
        within = r["tour_over_reference"] <= 1.03
        second = "" if scale.data["reference"] == "reference_tour" else (
            f", / reference_tour = {fmt(r['tour_over_reference_tour'], 5)}")
        t.add("100 cages planned in under 60 s, tour within 3 % of the reference heuristic",
              f"{fmt(r['plan_s'], 3)} s with {r['workers']} worker(s) "
              f"({fmt(r['legs_cpu_sum_s'], 3)} s of leg CPU); tour / "
              f"{scale.data['reference']} = {fmt(r['tour_over_reference'], 5)}{second}",
              "yes" if r["plan_s"] < 60 and within else "no")
    else:
        t.add("100 cages planned in under 60 s, tour within 3 % of the reference",
              "not measured (full scale suite not run)", "-")
    _issue_11_12(t, by, ctx)
    return t


def _issue_11_12(t: Table, by: dict[str, SuiteResult], ctx: BenchContext) -> None:
    """Issue 11 (fast flights, planning, render) and issue 12 (the envelope's speed)."""
    sim = by.get("sim")
    if sim is not None:
        d = sim.data
        t.add("issue 11: single-flight loop >= 0.5 x bare mj_step (loop_over_bare)",
              fmt(d["loop_over_bare"], 4), "yes" if d["loop_over_bare"] >= 0.5 else "no")
    else:
        t.add("issue 11: single-flight loop >= 0.5 x bare mj_step", "not measured", "-")
    env = by.get("envelope")
    if sim is not None and "batch_over_bare_per_core" in sim.data:
        d = sim.data
        ob, rt = d["batch_over_bare_per_core"], d["batch_real_time_factor"]
        t.add("issue 11: batch >= 0.8 x bare mj_step per core, batch >= 1000x real time",
              f"{fmt(ob, 4)} of bare per thread, {fmt(rt, 4)}x real time ({d['batch_runs']} "
              f"runs on {d['batch_threads']} threads, {fmt(d['batch_speedup'], 3)}x one "
              f"thread; auvsim.batch)", "yes" if ob >= 0.8 and rt >= 1000 else "no")
    if env is not None and "batch_over_bare_per_core_2_workers" in env.data:
        d = env.data
        ob, rt = d["batch_over_bare_per_core_2_workers"], d["batch_real_time_factor_2_workers"]
        t.add("issue 11: the envelope's runs as a batch (2 worker processes)",
              f"{fmt(ob, 4)} of bare per core, {fmt(rt, 4)}x real time",
              "yes" if ob >= 0.8 and rt >= 1000 else "no")
    elif sim is None or "batch_over_bare_per_core" not in sim.data:
        t.add("issue 11: batch >= 0.8 x bare mj_step per core, batch >= 1000x real time",
              "not measured (sim and envelope suites not run)", "-")
    order = by.get("order")
    big = [] if order is None else [r for r in order.data.get("large", [])
                                    if r.get("cages") == 100]
    if big:
        auto = [v for k, v in big[0]["methods"].items() if k.startswith("planner auto:")]
        ratio = float(auto[0]["ratio_to_reference"]) if auto else math.nan
        t.add("issue 11: 100-cage tour <= 1.001 x LKH-3 (default order backend)",
              fmt(ratio, 5), "yes" if ratio <= 1.001 else "no")
    else:
        t.add("issue 11: 100-cage tour <= 1.001 x LKH-3", "not measured (order suite without "
              "the 100-cage farm)", "-")
    render = by.get("render")
    rrows = [] if render is None else render.data.get("rows", [])
    if rrows:
        worst = min(rrows, key=lambda r: r["pipeline_over_bare_same_flags"])
        t.add("issue 11: render pipeline >= 0.9 x a bare Renderer with the same flags",
              "; ".join(f"{r['view']} {r['size'][0]}x{r['size'][1]} "
                        f"{fmt(r['pipeline_over_bare_same_flags'], 3)}" for r in rrows),
              "yes" if worst["pipeline_over_bare_same_flags"] >= 0.9 else "no")
    else:
        t.add("issue 11: render pipeline >= 0.9 x a bare Renderer", "not measured", "-")
    env = by.get("envelope")
    if env is not None:
        d = env.data
        part = " (--quick: 10 s runs)" if d["time_limit_s"] else ""
        t.add("issue 11/12: a 200-run group-a envelope in about a minute on 2 workers",
              f"{fmt(d['projected_200_run_wall_s_2_workers'], 4)} s projected from "
              f"{fmt(d['envelope_runs_per_s_2_workers'], 4)} runs/s{part}; scaling "
              f"efficiency {fmt(d['envelope_scaling_efficiency'], 3)}",
              "yes" if not d["time_limit_s"]
              and d["projected_200_run_wall_s_2_workers"] <= 90.0 else "no")
    else:
        t.add("issue 11/12: a 200-run group-a envelope in about a minute", "not measured", "-")
