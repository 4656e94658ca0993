"""The verdict of one flight (auvsim.verdict): the battery row agrees with simulate's exit."""

from __future__ import annotations

from typing import Any

from auvsim.verdict import failure_line, run_criteria


def _run(**over: Any) -> dict[str, Any]:
    run = {"contacts": 0, "contact_events": [], "inspection_points_reached": 10,
           "inspection_points_total": 10, "completed": True, "status": "completed",
           "min_clearance_m": 0.52, "min_clearance_obstacle": "cage_3",
           "min_clearance_time_s": 100.0, "battery_wh": 266.4, "battery_reserve": 0.2,
           "battery_fraction_used": 0.179, "electrical_energy_wh": 47.6,
           "battery_below_reserve": False}
    run.update(over)
    return run


def test_a_mission_within_the_battery_passes_every_row() -> None:
    rows = run_criteria(_run())
    assert [c.name for c in rows] == ["contacts", "mission completed",
                                      "minimum hull clearance", "battery"]
    assert all(c.passed for c in rows) and failure_line(rows) == ""
    assert rows[3].measured == "47.6 Wh, 17.9 %"


def test_a_mission_below_the_reserve_fails_on_the_battery_alone() -> None:
    rows = run_criteria(_run(battery_fraction_used=0.85, electrical_energy_wh=226.4,
                             battery_below_reserve=True))
    assert [c.passed for c in rows] == [True, True, True, False]
    assert failure_line(rows) == ("battery: 226.4 Wh, 85.0 % (required <= 80 % of the 266 Wh "
                                  "battery (reserve 20 %))")


def test_a_run_without_a_battery_has_no_battery_row() -> None:
    rows = run_criteria(_run(battery_wh=0.0))
    assert [c.name for c in rows] == ["contacts", "mission completed", "minimum hull clearance"]
