"""The vehicle's own flight log: every MAVLink datagram it sends and receives, and its internal channels.

Same MCAP layout as the ground station's (the logs package owns it), written from
the vehicle side, plus what only the vehicle knows: the true state, set-points,
rotor speeds, power and energy, load angles. log_time is simulated time (from
the flight's start, on the wall clock's epoch), so a log flown at any speed
factor replays on the flight's own schedule.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from logs import topics
from logs.writer import Recorder
from sim.layout import S_LOAD_R, S_POS, S_RATE, S_ROTOR, S_VEL
from sim.plant import load_angles

INTERNAL_HZ = 50.0


class FlightLog:
    def __init__(self, path: str | Path, flight, link: str = "", mission_file: str | Path | None = None):
        self.flight = flight
        self.t0_ns = time.time_ns() - int(flight.t * 1e9)
        self.rec = Recorder(path, side="vehicle", link=link, recording={"source": "vfc vehicle"})
        v = flight.vehicle
        capacity = flight.e_cap
        self.rec.set_vehicle(name=v.name, battery_capacity_j=capacity, mass_kg=v.mass,
                             load_kg=v.load.mass if v.load else 0.0)
        self.rec.write_parameters({d.name: (value, 6 if d.type == "INT32" else 9)
                                   for d, (_, value) in zip(flight.params.defs(), flight.params)}, self.now_ns())
        if mission_file:
            self.rec.attach_mission(Path(mission_file).read_text(), Path(mission_file).name, self.now_ns())
        self._faults = 0  # injected faults already written to topics.FAILURES
        flight.add_task("flightlog", INTERNAL_HZ, self._sample)

    def now_ns(self) -> int:
        return self.t0_ns + int(self.flight.t * 1e9)

    def tap(self, direction: str, data: bytes) -> None:
        """A Link tap: one datagram as it crossed the socket."""
        self.rec.record_datagram(data, direction, self.now_ns())

    def _sample(self, _t: float) -> None:
        f = self.flight
        x = f.x
        t_ns = self.now_ns()
        roll, pitch, yaw = f.plant.euler(x)
        rec = self.rec
        for fault in f.failures.injected[self._faults:]:
            rec.write_internal(topics.FAILURES, self.t0_ns + int(fault.t * 1e9), {
                "unit": fault.unit, "type": fault.type, "instance": fault.instance, "source": fault.source})
        self._faults = len(f.failures.injected)
        rec.write_internal(topics.TRUE_STATE, t_ns, {
            "x": x[S_POS], "y": x[S_POS + 1], "z": x[S_POS + 2], "vx": x[S_VEL], "vy": x[S_VEL + 1],
            "vz": x[S_VEL + 2], "roll": roll, "pitch": pitch, "yaw": yaw, "p": x[S_RATE], "q": x[S_RATE + 1],
            "r": x[S_RATE + 2]})
        (px, py, pz), (vx, vy, vz), _ = f.ap.sp
        rec.write_internal(topics.SETPOINT, t_ns, {"x": px, "y": py, "z": pz, "vx": vx, "vy": vy, "vz": vz,
                                                   "yaw": f.ap.yaw_sp})
        rec.write_internal(topics.MOTORS, t_ns, {"omega": [float(w) for w in x[S_ROTOR:S_ROTOR + 4]],
                                                 "command": [float(w) for w in f.ap.motor]})
        bat = f.plant.battery(x)
        left = f.energy_left
        rec.write_internal(topics.POWER, t_ns, {"power_w": bat["power_w"], "energy_used_j": f.e_cap - left,
                                                "energy_left_j": left, "capacity_j": f.e_cap,
                                                "voltage_v": bat["voltage_v"], "current_a": bat["current_a"]})
        if f.vehicle.load is not None:
            r = x[S_LOAD_R:S_LOAD_R + 3]
            alpha, beta = load_angles(x)
            swing = math.degrees(math.acos(max(-1.0, min(1.0, r[2] / math.sqrt(float(r @ r))))))
            rec.write_internal(topics.LOAD, t_ns, {"alpha": alpha, "beta": beta, "swing_deg": swing})

    def close(self, report: dict | None = None) -> None:
        if report is not None:
            self.rec.write_report(report)
        self.rec.close()
