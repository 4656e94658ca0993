"""One envelope from start to envelope.json: fly the runs, find the current tolerance,
compute the statistics, write the plots and the file (DESIGN.md §10).

envelope.json is written last and atomically (after the plots), so a folder holding
one holds a finished envelope. Its keys are those of §10 plus ``version``, ``flight``
(the settings a replay flies with), ``headings`` and ``timings``; the keys that measure
the machine rather than the mission are :data:`MACHINE_KEYS` (left out when comparing
two envelopes).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auvcommon import __version__
from auvcommon.errors import UserError
from auvcommon.io import atomic_write_json, to_jsonable
from auvsim.envelope import plots, stats
from auvsim.envelope.execute import cluster_client, map_runs, worker_count
from auvsim.envelope.flight import Job, fly_probe, fly_run
from auvsim.envelope.stats import DEFAULT_MAX_CONTACT_PROBABILITY, DEFAULT_MIN_CLEARANCE_M
from auvsim.envelope.tolerance import DEFAULT_HEADINGS, current_tolerance
from planner.uncertainty import Uncertainty

__all__ = [
    "DEFAULT_MAX_CONTACT_PROBABILITY",
    "DEFAULT_MIN_CLEARANCE_M",
    "ENVELOPE_FILE",
    "MACHINE_KEYS",
    "EnvelopeResult",
    "read_envelope",
    "run_envelope",
]

ENVELOPE_FILE = "envelope.json"
PLOT_FILES = {"clearance": "clearance_histogram.png", "legs": "leg_risk.png",
              "tolerance": "current_tolerance.png"}
MACHINE_KEYS = frozenset({"wall_time_s", "workers", "timings"})
_DROPPED = ("leg_labels", "wall_time_s", "traceback")  # worker-side keys, not in the file


@dataclass
class EnvelopeResult:
    """What :func:`run_envelope` produced: the document, its path, the files written and
    the reasons the envelope did not pass (empty when it passed)."""

    doc: dict[str, Any]
    path: Path
    written: list[Path]
    reasons: list[str]

    @property
    def passed(self) -> bool:
        return bool(self.doc["summary"]["passed"])


def run_envelope(job: Job, runs: int, out_dir: Path, *, plan_file: str,
                 max_contact_probability: float = DEFAULT_MAX_CONTACT_PROBABILITY,
                 workers: int | None = None, scheduler: str | None = None,
                 tolerance: bool = True, headings: int = DEFAULT_HEADINGS,
                 quiet: bool = True) -> EnvelopeResult:
    """Fly ``runs`` runs of ``job`` (and the tolerance probes) on the cluster and write
    ``out_dir``/envelope.json and the plots."""
    wall0 = time.perf_counter()
    with cluster_client(workers, scheduler) as client:
        n_workers = worker_count(client)
        if job.compiled_hydrodynamics is None:
            job = dataclasses.replace(job, compiled_hydrodynamics=compiled_for(
                job, math.ceil(runs / max(n_workers, 1))))
        t0 = time.perf_counter()
        records = map_runs(client, fly_run, job, range(runs), quiet=quiet,
                           desc=f"envelope {job.scenario.name}")
        runs_s = time.perf_counter() - t0
        tol: list[dict[str, Any]] = []
        tol_s = 0.0
        if tolerance:
            t1 = time.perf_counter()
            tol = current_tolerance(client, fly_probe, job, headings, quiet=quiet)
            tol_s = time.perf_counter() - t1
    labels: list[list[str]] = next(
        (r["leg_labels"] for r in records if r.get("leg_labels")), [])
    run_walls = [r.get("wall_time_s", 0.0) for r in records]
    clean = [{k: v for k, v in r.items() if k not in _DROPPED} for r in records]
    summary, reasons = stats.summarize(clean, max_contact_probability=max_contact_probability,
                                       min_clearance_m=job.min_clearance_m)
    legs = stats.leg_risk(clean, [(a, b) for a, b in labels])
    doc = {
        "scenario": _scenario_key(job),
        "plan_file": plan_file,
        "plan_sha256": plan_digest(job.plan),
        "seed": job.seed,
        "uncertainty": job.uncertainty.to_json(),
        "summary": summary,
        "legs": legs,
        "current_tolerance": tol,
        "runs": clean,
        "version": f"auvsim {__version__}",
        "flight": job.flight_settings(),
        "headings": headings if tolerance else 0,
    }
    out_dir = Path(out_dir)
    written = [
        plots.plot_clearance_histogram(clean, job.min_clearance_m,
                                       out_dir / PLOT_FILES["clearance"],
                                       title=f"{job.scenario.name}: clearance over "
                                             f"{summary['runs'] - summary['failed_runs']} runs"),
        plots.plot_leg_risk(legs, job.min_clearance_m, out_dir / PLOT_FILES["legs"],
                            title=f"{job.scenario.name}: per-leg clearance p5"),
    ]
    if tol:
        written.append(plots.plot_current_tolerance(
            tol, out_dir / PLOT_FILES["tolerance"], speed_range=job.uncertainty.current_speed,
            title=f"{job.scenario.name}: largest current tolerated (m/s)"))
    wall = time.perf_counter() - wall0
    doc["wall_time_s"] = wall
    doc["workers"] = n_workers
    doc["timings"] = {
        "runs_s": runs_s, "tolerance_s": tol_s,
        "runs_per_s": runs / runs_s if runs_s > 0 else None,
        "run_wall_time_s": {"mean": sum(run_walls) / len(run_walls) if run_walls else None,
                            "max": max(run_walls, default=None)},
    }
    path = atomic_write_json(out_dir / ENVELOPE_FILE, to_jsonable(doc))
    written.append(path)
    return EnvelopeResult(doc, path, written, reasons)


def compiled_for(job: Job, runs_per_worker: int) -> bool:
    """Whether a worker flying ``runs_per_worker`` runs of ``job`` should load the compiled
    hydrodynamics: when its physics steps together pay for the load
    (:data:`auvsim.flight.COMPILED_MIN_STEPS`). The runs are the same bits either way."""
    from auvsim.flight import COMPILED_MIN_STEPS, DEFAULT_TIMESTEP

    span = job.time_limit_s if job.time_limit_s is not None else job.nominal_duration_s
    return runs_per_worker * span / DEFAULT_TIMESTEP >= COMPILED_MIN_STEPS


def _scenario_key(job: Job) -> str:
    from auvsim.runner import scenario_key

    return scenario_key(job.scenario)


def read_envelope(folder: Path) -> dict[str, Any]:
    """Read ``folder``/envelope.json (or the file itself); one-line UserError if unusable."""
    p = Path(folder)
    if p.is_dir():
        p = p / ENVELOPE_FILE
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"cannot read envelope file {str(p)!r}: {exc}") from None
    need = ("seed", "uncertainty", "runs", "flight")
    if not isinstance(doc, dict) or any(k not in doc for k in need):
        raise UserError(f"{str(p)!r} is not an envelope.json (it lacks {need})")
    return doc


def replay_settings(doc: dict[str, Any], k: int) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """Run ``k`` of an envelope document: its :class:`RunDisturbance`, the simulate()
    keywords it was flown with, and its record."""
    from auvsim.disturbances import RunDisturbance

    runs = {int(r["index"]): r for r in doc["runs"]}
    if k not in runs:
        raise UserError(f"--envelope-run {k} is not a run of this envelope "
                        f"(runs 0 to {len(runs) - 1})")
    rec = runs[k]
    if rec.get("params") is None:
        raise UserError(f"envelope run {k} failed ({rec.get('error')}); nothing to replay")
    u = Uncertainty.from_json(doc["uncertainty"])
    d = RunDisturbance.from_json(rec["params"], u)
    f = doc["flight"]
    kwargs = {"control_hz": float(f["control_hz"]), "time_limit": f["time_limit_s"],
              "current_feedforward": bool(f["current_feedforward"]), "seed": int(doc["seed"])}
    return d, kwargs, rec


def plan_digest(plan: Any) -> str:
    """SHA-256 of the plan's waypoints and inspection indices (what a replay must match)."""
    doc = {"waypoints": [[float(c) for c in w] for w in plan.waypoints],
           "inspection_waypoints": [int(i) for i in plan.inspection_waypoints]}
    return hashlib.sha256(json.dumps(doc).encode()).hexdigest()


def replay_options(envelope: Path, k: int, scenario: Any, plan: Any
                   ) -> tuple[dict[str, Any], dict[str, Any]]:
    """``simulate()`` keywords that fly run ``k`` of the envelope in ``envelope`` again,
    and that run's record; refuses (UserError) a scenario or plan other than the
    envelope's."""
    from auvsim.runner import scenario_key

    doc = read_envelope(envelope)
    if doc.get("scenario") != scenario_key(scenario):
        raise UserError(f"the envelope is of scenario {doc.get('scenario')!r}, "
                        f"not {scenario_key(scenario)!r}")
    if doc.get("plan_sha256") != plan_digest(plan):
        raise UserError("the plan differs from the one the envelope flew "
                        f"({doc.get('plan_file')!r})")
    d, kwargs, rec = replay_settings(doc, int(k))
    kwargs["disturbance"] = d
    return kwargs, rec


def replay_note(record: Any, expected: dict[str, Any]) -> str:
    """One line: does the replay reproduce the envelope's record of the run?"""
    a, b = record.min_clearance_m, expected.get("min_clearance_m")
    same = a == b and record.contacts == expected.get("contacts")
    return (f"envelope run {expected['index']}: min clearance {a!r} m, envelope {b!r} m "
            f"({'identical' if same else 'DIFFERENT'})")
