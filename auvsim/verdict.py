"""The pass/fail criteria of a flight and of an envelope, as rows a person can read.

One home for "is this mission acceptable": the report page (:mod:`auvsim.report`), the
pytest plugin (:mod:`auvsim.pytest_plugin`) and ``auvsim certify`` all judge with these
functions, so a mission that fails in CI fails on the page for the same reason.

A single flight (run.json, DESIGN.md §5) passes when it made zero contacts, completed the
mission (every inspection point reached) and kept a hull clearance of at least
``min_clearance_m`` (default :data:`auvsim.envelope.stats.DEFAULT_MIN_CLEARANCE_M`, the
envelope's default criterion of DESIGN.md §10, re-exported here) and, where run.json has
the battery's figures, left the battery's reserve unused (as ``simulate``'s exit code
does). An envelope
(envelope.json, §10) passes on its own
``summary.passed``: the Wilson interval's upper end of P(contact) at most
``max_contact_probability`` and the 1st percentile of the runs' minimum clearance at least
``min_clearance_m``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from auvsim.envelope.stats import DEFAULT_MIN_CLEARANCE_M

__all__ = [
    "DEFAULT_MIN_CLEARANCE_M",
    "Criterion",
    "envelope_criteria",
    "failure_line",
    "run_criteria",
]


@dataclass(frozen=True)
class Criterion:
    """One row of a verdict: what is required, what was measured, and whether it holds."""

    name: str
    requirement: str
    measured: str
    passed: bool

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "requirement": self.requirement,
                "measured": self.measured, "passed": self.passed}

    def line(self) -> str:
        """``"<name>: <measured> (required <requirement>)"``."""
        return f"{self.name}: {self.measured} (required {self.requirement})"


def run_criteria(run: Mapping[str, Any], min_clearance_m: float = DEFAULT_MIN_CLEARANCE_M
                 ) -> list[Criterion]:
    """The criteria of one flight, from a run.json document: contacts, completion,
    clearance, and the battery's reserve where run.json has a battery."""
    contacts = int(run["contacts"])
    events = list(run.get("contact_events") or [])
    where = ", ".join(f"{e.get('obstacle', '?')} at t = {float(e.get('time', 0.0)):.1f} s"
                      for e in events[:3])
    if len(events) > 3:
        where += f" and {len(events) - 3} more"
    measured = f"{contacts}" + (f" ({where})" if contacts and where else "")
    reached, total = int(run["inspection_points_reached"]), int(run["inspection_points_total"])
    completed = bool(run["completed"])
    status = str(run.get("status", ""))
    done = f"{reached}/{total} inspection points" + (
        "" if completed else f", {status}: {run.get('status_message', '')}".rstrip(": "))
    clearance = run.get("min_clearance_m")
    if clearance is None:
        c_text, c_ok = "not measured", False
    else:
        obstacle = run.get("min_clearance_obstacle") or "?"
        at = run.get("min_clearance_time_s")
        c_text = f"{float(clearance):.3f} m to {obstacle}" + (
            "" if at is None else f" at t = {float(at):.1f} s")
        c_ok = float(clearance) >= min_clearance_m
    rows = [
        Criterion("contacts", "0", measured, contacts == 0),
        Criterion("mission completed", f"all {total} inspection points, status completed",
                  done, completed),
        Criterion("minimum hull clearance", f">= {min_clearance_m:g} m", c_text, c_ok),
    ]
    battery_wh = float(run.get("battery_wh") or 0.0)
    if battery_wh > 0:  # a run.json with the battery (issue 15); older ones have none
        reserve = float(run.get("battery_reserve", 0.0))
        used = float(run.get("battery_fraction_used", 0.0))
        rows.append(Criterion(
            "battery", f"<= {100 * (1 - reserve):.0f} % of the {battery_wh:.0f} Wh battery "
                       f"(reserve {100 * reserve:.0f} %)",
            f"{float(run.get('electrical_energy_wh', 0.0)):.1f} Wh, {100 * used:.1f} %",
            not bool(run.get("battery_below_reserve", False))))
    return rows


def envelope_criteria(envelope: Mapping[str, Any]) -> list[Criterion]:
    """The envelope's two criteria (DESIGN.md §10), from an envelope.json document."""
    s = envelope["summary"]
    crit = s["criteria"]
    lo, hi = s["p_contact_ci95"]
    p_max = float(crit["max_contact_probability"])
    c_min = float(crit["min_clearance_m"])
    p1 = s["min_clearance_percentiles_m"].get("p1")
    return [
        Criterion(
            "P(contact), upper end of the Wilson 95 % interval", f"<= {p_max:g}",
            f"{float(hi):.4f} (P = {float(s['p_contact']):.4f}, {s['contact_runs']} of "
            f"{s['runs']} runs; interval [{float(lo):.4f}, {float(hi):.4f}])",
            float(hi) <= p_max,
        ),
        Criterion(
            "1st percentile of the runs' minimum clearance", f">= {c_min:g} m",
            "not measured" if p1 is None else f"{float(p1):.3f} m",
            p1 is not None and float(p1) >= c_min,
        ),
    ]


def failure_line(criteria: Sequence[Criterion]) -> str:
    """The failed criteria in one line (empty when all hold)."""
    return "; ".join(c.line() for c in criteria if not c.passed)
