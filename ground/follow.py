"""Following a flight from the ground: telemetry turned into the FlightRecord that ground.verdicts judges.

The vehicle's own clock (time_boot_ms) stamps every sample and event, so a
flight flown at a speed factor is judged in its own time. Positions are
LOCAL_POSITION_NED, the heading ATTITUDE's yaw, the battery BATTERY_STATUS
(power = voltage x current, energy = capacity - energy_consumed).
"""

from __future__ import annotations

import math

import numpy as np

from .station import VehicleState, mav
from .verdicts import Event, FlightRecord

LANDED_ON_GROUND = 1


class Follower:
    """Collects one vehicle's telemetry as columns and its protocol events as Events."""

    def __init__(self, v: VehicleState, battery_energy_j: float):
        self.v = v
        self.energy0 = battery_energy_j
        self.rows: list[tuple] = []
        self.events: list[Event] = []
        self.t = 0.0
        self.yaw = 0.0
        self.power = 0.0
        # energy left, known from the first BATTERY_STATUS of this flight (energy_consumed counts since the
        # vehicle started, so a second flight on one `vfc run` must not start from the full capacity)
        self.energy: float | None = None
        last = v.last("BATTERY_STATUS")
        if last is not None and last.energy_consumed >= 0:
            self.energy = battery_energy_j - last.energy_consumed * 100.0
        self.landed = 1.0
        self.seq = -1
        self.done = False
        self.count: int | None = None
        self.crashed = False
        self.crash_reason = ""
        self.battery: list[tuple[float, float]] = []  # (vehicle time s, battery power W) per BATTERY_STATUS

    def begin(self) -> None:
        """The mission starts now: forget the mission progress a previous flight left behind (a vehicle
        reports its last MISSION_CURRENT, possibly "complete", until the new mission starts)."""
        self.events = [e for e in self.events if e.kind not in ("mission_current", "item_reached", "mission_done")]
        self.seq = -1
        self.done = False

    def __call__(self, src: VehicleState, msg) -> None:
        if src is not self.v:
            return
        name = msg.get_type()
        if hasattr(msg, "time_boot_ms"):
            self.t = msg.time_boot_ms / 1000.0
        if name == "LOCAL_POSITION_NED":
            self.rows.append((self.t, msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, self.yaw, self.power,
                              self.energy, self.landed))
        elif name == "ATTITUDE":
            self.yaw = msg.yaw
        elif name == "BATTERY_STATUS":
            volts = msg.voltages[0] / 1000.0 if msg.voltages[0] != 65535 else math.nan
            amps = msg.current_battery / 100.0 if msg.current_battery >= 0 else 0.0
            self.power = volts * amps if math.isfinite(volts) else 0.0
            self.battery.append((self.t, self.power))
            if msg.energy_consumed >= 0:
                self.energy = self.energy0 - msg.energy_consumed * 100.0  # hJ -> J
        elif name == "EXTENDED_SYS_STATE":
            landed = 1.0 if msg.landed_state == LANDED_ON_GROUND else 0.0
            if landed and not self.landed:
                self.events.append(Event(self.t, "landed"))
            elif not landed and self.landed:
                self.events.append(Event(self.t, "takeoff"))
            self.landed = landed
        elif name == "MISSION_CURRENT":
            if msg.seq != self.seq:
                self.seq = msg.seq
                self.events.append(Event(self.t, "mission_current", msg.seq))
            total = getattr(msg, "total", 0)
            if total and total != 65535:
                self.count = total
            if getattr(msg, "mission_state", 0) == mav.MISSION_STATE_COMPLETE and not self.done:
                self.done = True
                self.events.append(Event(self.t, "mission_done", msg.seq))
        elif name == "MISSION_ITEM_REACHED":
            self.events.append(Event(self.t, "item_reached", msg.seq))
            if self.count is not None and msg.seq == self.count - 1 and not self.done:
                self.done = True
                self.events.append(Event(self.t, "mission_done", msg.seq))
        elif name == "STATUSTEXT":
            self.events.append(Event(self.t, "status", -1, msg.text))
            if msg.text.lower().startswith("crash"):
                self.crashed = True
                self.crash_reason = msg.text

    def record(self, vehicle_name: str, home, armed: bool) -> FlightRecord:
        cols = ("t", "x", "y", "z", "vx", "vy", "vz", "yaw", "power_w", "energy_j", "landed")
        first = next((r[9] for r in self.rows if r[9] is not None), self.energy0)
        rows = [r if r[9] is not None else (*r[:9], first, r[10]) for r in self.rows]
        data = np.array(rows, dtype=float).reshape(-1, len(cols))
        trace = {c: data[:, i] for i, c in enumerate(cols)}
        touchdown = math.nan
        landings = [e.t for e in self.events if e.kind == "landed"]
        if landings and len(trace["t"]):
            w = (trace["t"] >= landings[-1] - 1.0) & (trace["t"] <= landings[-1])
            if w.any():
                touchdown = float(np.max(trace["vz"][w]))
        used = None
        if len(self.battery) >= 2:  # this flight's energy: the battery power integrated on the vehicle's clock
            bt, bp = np.array(self.battery).T
            used = float(np.trapezoid(bp, bt))
        return FlightRecord(vehicle=vehicle_name, home=home, trace=trace, events=self.events, energy_used_j=used,
                            sim_time_s=float(trace["t"][-1] - trace["t"][0]) if len(trace["t"]) else 0.0,
                            touchdown_speed=touchdown, crashed=self.crashed, crash_reason=self.crash_reason,
                            armed_at_end=armed, has_battery=self.energy0 > 0,
                            energy_left_j=self.energy if self.energy is not None else first)
