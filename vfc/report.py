"""The autopilot's mission report: its own true-state trace judged by ground.verdicts.

`vfc fly` and `ground fly` share the requirement evaluators; this adapter turns a
Flight (plant + autopilot) into the FlightRecord they judge.
"""

from __future__ import annotations

from ground.verdicts import FlightRecord, evaluate as _evaluate, format_report

__all__ = ["evaluate", "format_report", "record_of"]


def record_of(flight) -> FlightRecord:
    return FlightRecord(
        vehicle=flight.vehicle.name, home=flight.home, trace=flight.trace.as_dict(), events=flight.ap.events,
        sim_time_s=flight.t, touchdown_speed=flight.touchdown_speed, crashed=flight.crashed,
        crash_reason=flight.ap.commander.crash_reason, armed_at_end=flight.ap.armed,
        has_battery=flight.vehicle.battery is not None, energy_left_j=flight.energy_left)


def evaluate(flight, mission_path: str, items, wall_time_s: float, requirements: dict | None = None) -> dict:
    """The mission report of a flown Flight, as a JSON-ready dict (requirements: ground.verdicts.resolve's)."""
    return _evaluate(record_of(flight), mission_path, items, wall_time_s, requirements)
