"""Threads as a batch of flights: what two threads give on flights of one mission.

The compiled hydrodynamics (:mod:`auvsim.hydro_kernel`) leave no Python inside
``mj_step``, which releases the GIL, so flights in threads can overlap their physics;
guidance, control, the monitor and the recorder still hold the GIL. This measures it:
``--runs`` envelope runs of the group-a plan (the default uncertainty, seed 0, each cut at
``--time-limit`` s of mission) flown one after another in one thread, then by a pool of
``--threads`` threads, in one process, and checks that every run's trajectory is the same
bits both ways. Prints a table and writes JSON (``--out``).

    python scripts/batch_threads.py [--runs 4] [--threads 2] [--time-limit 120] [--out F]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "disable")


from flight_digests import arrays_digest  # noqa: E402  (scripts/, beside this one)

from auvcommon.io import atomic_write_json  # noqa: E402
from auvsim.disturbances import draw, run_rng  # noqa: E402
from auvsim.flight import assemble, fly, nominal_mission_time  # noqa: E402
from planner.mission import plan_mission  # noqa: E402
from planner.scenario import load_scenario  # noqa: E402
from planner.uncertainty import Uncertainty  # noqa: E402


def _fly(scenario: Any, plan: Any, k: int, limit: float) -> dict[str, Any]:
    d = draw(Uncertainty(), run_rng(0, k), nominal_mission_time(plan, scenario))
    flight = assemble(scenario, plan, disturbance=d, time_limit=limit,
                      compiled_hydrodynamics=True)
    t0 = time.perf_counter()
    log = fly(flight)
    return {"run": k, "digest": arrays_digest(flight.recorder.arrays()), "steps": log.steps,
            "updates": log.updates, "fly_s": time.perf_counter() - t0,
            "stage_s": log.stage_s}


def _commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(Path(__file__).parent), "rev-parse", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--time-limit", type=float, default=120.0)
    ap.add_argument("--out", type=Path, default=Path("docs/results/fast-flight/threads.json"))
    args = ap.parse_args(argv)
    if args.runs < 1 or args.threads < 1 or not args.time_limit > 0:
        print("batch_threads: --runs and --threads must be >= 1, --time-limit > 0",
              file=sys.stderr)
        return 2
    scenario = load_scenario("group-a")
    plan = plan_mission(scenario, "de-pso", 0)
    _fly(scenario, plan, 0, 2.0)  # warm: gain design, compiled kernel, caches
    ks = list(range(args.runs))
    t0 = time.perf_counter()
    alone = [_fly(scenario, plan, k, args.time_limit) for k in ks]
    t_alone = time.perf_counter() - t0
    t0 = time.perf_counter()
    with ThreadPoolExecutor(args.threads) as pool:
        threaded = list(pool.map(lambda k: _fly(scenario, plan, k, args.time_limit), ks))
    t_threads = time.perf_counter() - t0
    same = all(a["digest"] == b["digest"] for a, b in zip(alone, threaded, strict=True))
    steps = sum(r["steps"] for r in alone)
    mission_s = steps * 0.01
    physics = sum(r["stage_s"]["physics"] for r in alone)
    doc = {
        "command": "python scripts/batch_threads.py " + " ".join(argv or sys.argv[1:]),
        "commit": _commit(), "load_average": list(os.getloadavg()),
        "cpu_count": os.cpu_count(), "runs": args.runs, "threads": args.threads,
        "time_limit_s": args.time_limit, "sim_steps": steps,
        "one_thread_wall_s": t_alone, "threads_wall_s": t_threads,
        "speedup": t_alone / t_threads,
        "one_thread_real_time_factor": mission_s / t_alone,
        "threads_real_time_factor": mission_s / t_threads,
        "physics_share_one_thread": physics / t_alone,
        "identical_to_flying_alone": same,
        "runs_detail": [{k: r[k] for k in ("run", "digest", "steps", "fly_s")}
                        for r in alone],
    }
    print(f"{args.runs} runs x {args.time_limit:g} s: one thread {t_alone:.2f} s, "
          f"{args.threads} threads {t_threads:.2f} s, speedup {t_alone / t_threads:.3f}; "
          f"physics {100 * physics / t_alone:.1f} % of one thread's wall; "
          f"identical: {same}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, doc)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
