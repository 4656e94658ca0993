"""Cost of the guidance stage of a flight, per 25 Hz control update, in two source trees.

The guidance stage of :func:`auvsim.flight.fly` is ``VehicleState.from_qpos_qvel``, the
navigation estimate (``NavigationEstimate.seen``, envelope runs only) and
``Guidance.update``; ``FlightLog.stage_s["guidance"]`` times it. Two figures per flight:

- ``fly_us``: ``stage_s["guidance"] / updates`` of one whole flight (the stage inside
  the loop, as the bench sees it);
- ``replay_us``: the same stage replayed alone on the flight's recorded vehicle states
  (``qpos``/``qvel`` and the time at each update), fresh guidance and navigation each
  repeat, best of ``--repeat``: less noise from the other stages;
- ``replay_cpu_us``: that replay in process CPU time (``time.process_time``), which
  leaves out the time other processes hold the shared cores.

The replay also digests every guidance output (reference, heading, mode, segment,
cross-track error, arc length, hold time), so the two trees are shown to agree bit for
bit. Flights: group-a nominal and envelope run ``k`` of seed 0 (navigation noise,
turbulence; ``draw(Uncertainty(), run_rng(0, k), 760)``, as the golden check).

    python scripts/bench_guidance.py --base /path/to/main/tree [--rounds 3] \
        [--time-limit 150] [--out docs/results/fast-flight/guidance.json]

Each tree runs in its own child process (``PYTHONPATH=<tree>``), the trees alternating
round by round; the JSON holds every round, the medians and the ratios this / base.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parents[1]
KEYS = ("fly_us", "replay_us", "replay_cpu_us")


def _child(time_limit: float, env_run: int, repeat: int) -> dict[str, Any]:
    import numpy as np

    from auvsim import flight
    from auvsim.disturbances import draw, run_rng
    from planner.mission import plan_mission
    from planner.scenario import load_scenario
    from planner.uncertainty import Uncertainty

    sc = load_scenario("group-a")
    plan = plan_mission(sc, "de-pso", 0)
    out: dict[str, Any] = {}
    for name, dist in (("a-nominal", None),
                       (f"a-env{env_run}", draw(Uncertainty(), run_rng(0, env_run), 760.0))):
        fl = flight.assemble(sc, plan, time_limit=time_limit, disturbance=dist)
        rows: list[tuple[float, np.ndarray, np.ndarray]] = []
        cls = flight.VehicleState
        orig = cls.from_qpos_qvel

        def spy(qpos: np.ndarray, qvel: np.ndarray, _orig: Any = orig, _d: Any = fl.data,
                _rows: list[Any] = rows) -> Any:
            _rows.append((float(_d.time), np.array(qpos, dtype=float),
                         np.array(qvel, dtype=float)))
            return _orig(qpos, qvel)

        cls.from_qpos_qvel = spy  # type: ignore[method-assign]
        try:
            log = flight.fly(fl)
        finally:
            cls.from_qpos_qvel = orig  # type: ignore[method-assign]
        fly_us = log.stage_s["guidance"] / log.updates * 1e6
        guidance = fl.guidance
        best = best_cpu = float("inf")
        digest = ""
        for _ in range(repeat):
            guidance.reset()
            nav = None if dist is None else dist.navigation()
            outs = []
            clock, cpu = time.perf_counter, time.process_time
            t0, c0 = clock(), cpu()
            for t, q, v in rows:
                state = cls.from_qpos_qvel(q, v)
                if nav is not None:
                    state = nav.seen(t, state)
                outs.append(guidance.update(t, state.position, state.velocity, state.yaw))
            best = min(best, clock() - t0)
            best_cpu = min(best_cpu, cpu() - c0)
            h = hashlib.sha256()
            for g in outs:
                h.update(np.asarray(g.position_ref, dtype=float).tobytes())
                h.update(np.asarray(g.velocity_ref, dtype=float).tobytes())
                h.update(np.array([g.yaw_ref, g.yaw_rate_ref, g.cross_track_error, g.path_s,
                                   g.hold_elapsed, g.mode, g.segment,
                                   -1 if g.reached is None else g.reached,
                                   -1 if g.inspected is None else g.inspected]).tobytes())
            digest = h.hexdigest()[:16]
        out[name] = {"updates": log.updates, "status": log.status,
                     "fly_us": fly_us, "replay_us": best / len(rows) * 1e6,
                     "replay_cpu_us": best_cpu / len(rows) * 1e6,
                     "replay_updates": len(rows), "digest": digest}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, help="the reference source tree (main)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3, help="replays per flight (best)")
    ap.add_argument("--time-limit", type=float, default=150.0, help="s of mission per flight")
    ap.add_argument("--env-run", type=int, default=1, help="envelope run k of seed 0")
    ap.add_argument("--out", type=Path, default=HERE / "docs/results/fast-flight/guidance.json")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(json.dumps(_child(a.time_limit, a.env_run, a.repeat)))
        return 0
    if a.base is None:
        print("bench_guidance: --base TREE is required", file=sys.stderr)
        return 2
    from auvcommon.io import atomic_write_json
    from auvsim.bench.common import machine_info

    trees = {"base": a.base.resolve(), "this": HERE}
    load0 = list(os.getloadavg())
    rounds: dict[str, list[dict[str, Any]]] = {"base": [], "this": []}
    for r in range(a.rounds):
        for label, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=str(tree))
            cmd = [sys.executable, str(Path(__file__).resolve()), "--child",
                   "--time-limit", str(a.time_limit), "--env-run", str(a.env_run),
                   "--repeat", str(a.repeat)]
            res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            rounds[label].append(json.loads(res.stdout.strip().splitlines()[-1]))
            print(f"round {r} {label}: " + ", ".join(
                f"{k} fly {v['fly_us']:.1f} replay {v['replay_us']:.1f} "
                f"cpu {v['replay_cpu_us']:.1f} us"
                for k, v in rounds[label][-1].items()), flush=True)
    summary: dict[str, Any] = {}
    for case in rounds["base"][0]:
        row: dict[str, Any] = {}
        for label in trees:
            for key in KEYS:
                row[f"{key}_{label}"] = statistics.median(x[case][key] for x in rounds[label])
        for key in KEYS:
            row[f"{key}_this_over_base"] = row[f"{key}_this"] / row[f"{key}_base"]
        digests = {x[case]["digest"] for lab in trees for x in rounds[lab]}
        row["outputs_identical"] = len(digests) == 1
        row["updates"] = rounds["this"][0][case]["updates"]
        summary[case] = row
    for case, row in summary.items():
        print(f"{case}: fly {row['fly_us_base']:.1f} -> {row['fly_us_this']:.1f} us "
              f"({row['fly_us_this_over_base']:.3f}), replay {row['replay_us_base']:.1f} -> "
              f"{row['replay_us_this']:.1f} us ({row['replay_us_this_over_base']:.3f}), cpu "
              f"{row['replay_cpu_us_base']:.1f} -> {row['replay_cpu_us_this']:.1f} us "
              f"({row['replay_cpu_us_this_over_base']:.3f}), "
              f"identical {row['outputs_identical']}")
    doc = {"command": "python scripts/bench_guidance.py " + " ".join(
               sys.argv[1:] if argv is None else argv),
           "base_tree": str(trees["base"]), "time_limit_s": a.time_limit,
           "load_average_start": load0, "machine": machine_info(),
           "summary": summary, "rounds": rounds}
    atomic_write_json(a.out, doc)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
