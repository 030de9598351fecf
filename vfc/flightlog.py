"""The vehicle's own flight log: every MAVLink datagram it sends and receives, its internal channels, and the
same Foxglove channels a ground log has, taken from the autopilot's state rather than from telemetry.

Same MCAP layout as the ground station's (the logs package owns it), written from the vehicle side, plus what
only the vehicle knows: the true state, set-points, rotor speeds, power and energy, load angles. The viewer
channels (/vehicle/tf, pose, gps, scene, log, state, attitude, setpoint) come from the autopilot's estimate
(the plant's true state with perfect sensing) and its commander: mode by name, arming, the mission item,
landed state and failsafes, and every text it says. On simulated sensors the log also holds the estimate
with its 1-sigma beside the true state, every innovation and each sensor's raw samples
(vfc.estimator.record; logs.topics.ESTIMATE, INNOVATIONS, sensor_topic).

log_time is simulated time (from the flight's start, on the wall clock's epoch, equal to the time_boot_ms
the telemetry carries), so the log reads on the vehicle's clock at any speed factor; publish_time is the
wall time of writing. With `sim_clock` (`vfc fly`: a flight with no link, so nothing in it depends on the
wall clock) the log is on the simulated clock alone: log_time and publish_time are simulated time from
SIM_EPOCH_NS, chunks close by size and, paced, every DEFAULT_CHUNK_AGE_S x speed of simulated time, the
session id is a digest of the flight's inputs and the report keeps no wall-clock figures, so the same
flight and seed give the same bytes.

With `live` (a logs.live.LiveServer) the same channels are served to Foxglove as they are written; with
`path=None` only served, and then decimated so that serving costs the vehicle's loop little at any speed:
the internal and viewer channels are sampled at LIVE_HZ of sim time and at most LIVE_HZ per wall second,
each MAVLink message type is decoded at most LIVE_MAVLINK_HZ per wall second and only while a client takes
its channel (its header bytes are looked at, not parsed, to decide), and the autopilot's texts and state
changes are never dropped (they are read from its event
list at the next sample).
"""

from __future__ import annotations

import hashlib
import math
import time
from datetime import UTC, datetime
from pathlib import Path

from logs import topics
from logs.geodesy import local_to_global
from logs.viewer import LOG_LEVEL
from logs.writer import DEFAULT_CHUNK_AGE_S, Recorder
from sim.layout import S_LOAD_R, S_POS, S_RATE, S_ROTOR, S_VEL
from sim.plant import load_angles
from sim.sensors.config import MagConfig

INTERNAL_HZ = 50.0
LIVE_HZ = 25.0  # live-only: the channels sampled at most this often per wall second (and per second of sim time)
LIVE_MAVLINK_HZ = 10.0  # live-only: each MAVLink message type decoded at most this often per wall second
LANDED = {True: "on ground", False: "in air"}
# a simulated flight's date: the start of the year of the World Magnetic Model epoch its compass is
# simulated at (sim.sensors MagConfig.epoch, a decimal year: 2026.0, 2026-01-01T00:00Z)
SIM_EPOCH_NS = int(datetime(int(MagConfig.epoch), 1, 1, tzinfo=UTC).timestamp()) * 1_000_000_000
WALL_CLOCK_REPORT_KEYS = ("wall_time_s", "realtime_factor", "loop_timing")


class _SimClock:
    """The recorder's clock on a simulated flight: its simulated time (publish_time = log_time)."""

    def __init__(self, log: "FlightLog"):
        self.log = log

    def now_ns(self) -> int:
        return self.log.now_ns()


class FlightLog:
    def __init__(self, path: str | Path | None, flight, link: str = "", mission_file: str | Path | None = None,
                 live=None, sim_clock: bool = False, speed: float = math.inf, inputs: str = ""):
        self.flight = flight
        self.sim_clock = sim_clock
        recording = {"source": "vfc vehicle"}
        if sim_clock:
            self.t0_ns = SIM_EPOCH_NS
            mission = Path(mission_file).read_bytes() if mission_file else b""
            recording["session"] = hashlib.sha256(mission + inputs.encode() + repr(list(flight.params)).encode()
                                                  ).hexdigest()[:32]
            self._chunk_age_ns = int(DEFAULT_CHUNK_AGE_S * speed * 1e9) if math.isfinite(speed) else None
        else:
            self.t0_ns = time.time_ns() - int(flight.t * 1e9)
        self.rec = Recorder(path, side="vehicle", link=link, recording=recording, live=live, derive=False,
                            **({"clock": _SimClock(self), "chunk_age_s": None} if sim_clock else {}))
        v = flight.vehicle
        capacity = flight.e_cap
        self.rec.set_vehicle(name=v.name, battery_capacity_j=capacity, mass_kg=v.mass,
                             load_kg=v.load.mass if v.load else 0.0, arm_m=v.rotors.arm_length,
                             sysid=int(flight.params.get("MAV_SYS_ID")), compid=1, autopilot="MAV_AUTOPILOT_PX4",
                             type="MAV_TYPE_QUADROTOR")
        self.rec.write_parameters({d.name: (value, 6 if d.type == "INT32" else 9)
                                   for d, (_, value) in zip(flight.params.defs(), flight.params)}, self.now_ns())
        with self.rec.locked():
            self.viewer = self.rec.viewer()
            self.viewer.set_home(*flight.home)
        if mission_file:
            self.rec.attach_mission(Path(mission_file).read_text(), Path(mission_file).name, self.now_ns())
        self._events = len(flight.ap.events)
        self._decimate = path is None
        self._live_period_ns = int(1e9 / LIVE_HZ)
        self._frame_period_ns = int(1e9 / LIVE_MAVLINK_HZ)
        self._last_sample = -self._live_period_ns
        self._last_frame: dict[int, int] = {}
        self._faults = 0  # injected faults already written to topics.FAILURES
        self._sensing = None  # a vfc.estimator.record.SensingRecord once the flight flies on sensors
        flight.add_task("flightlog", LIVE_HZ if self._decimate else INTERNAL_HZ, self._sample)

    def now_ns(self) -> int:
        return self.t0_ns + int(self.flight.t * 1e9)

    def tap(self, direction: str, data: bytes) -> None:
        """A Link tap: one datagram as it crossed the socket."""
        if self._decimate:
            key = _msgid(data)
            now = time.monotonic_ns()
            if now - self._last_frame.get(key, -self._frame_period_ns) < self._frame_period_ns:
                return
            self._last_frame[key] = now
            if key >= 0 and not self.rec.wanted(*_source(data), key):
                return  # its channel is advertised and no client takes it
        self.rec.record_datagram(data, direction, vehicle_ns=self.now_ns())

    def _sample(self, _t: float) -> None:
        if self.sim_clock and self._chunk_age_ns is not None:
            self.rec.close_old_chunk(self._chunk_age_ns)
        if self._decimate:
            now = time.monotonic_ns()
            if now - self._last_sample < self._live_period_ns:
                return
            self._last_sample = now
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
        if f.sensing is not None:
            self._estimate(t_ns)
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
        self._viewer(t_ns, (px, py, pz), f.ap.yaw_sp)

    def _estimate(self, t_ns: int) -> None:
        """The estimate at the true state's time; the samples and innovations new since the last, at theirs."""
        if self._sensing is None:
            from .estimator.record import SensingRecord

            self._sensing = SensingRecord(self.flight.sensing)
        rec, s = self.rec, self._sensing
        rec.write_internal(topics.ESTIMATE, t_ns, s.estimate())
        for sensor, t, values in s.samples():
            rec.write_internal(topics.sensor_topic(sensor), self.t0_ns + int(t * 1e9), values)
        for kind, t, innov, sd, ratio in s.innovations():
            rec.write_internal(topics.INNOVATIONS, self.t0_ns + int(t * 1e9),
                               {"kind": kind, "innovation": innov, "sd": sd, "test_ratio": ratio})

    def _viewer(self, t_ns: int, sp: tuple[float, float, float], yaw_sp: float) -> None:
        """The Foxglove channels from the autopilot's estimate and state, as a ground log has them."""
        f = self.flight
        est = f.est()
        cmd = f.ap.commander
        n, e, d = est.pos
        with self.rec.locked():
            v = self.viewer
            v.position_ned(t_ns, n, e, d, est.vel)
            v.attitude_ned(t_ns, est.q)
            lat, lon, alt = local_to_global(f.home, n, e, -d)
            v.fix(t_ns, lat, lon, alt, est.vel, est.yaw % (2 * math.pi), throttle=True)
            for ev in f.ap.events[self._events:]:
                if ev.kind == "status":
                    v.text(t_ns, LOG_LEVEL[ev.severity & 7], ev.text, "vfc")
                elif ev.kind == "item_reached":
                    v.text(t_ns, LOG_LEVEL[6], f"Mission item {ev.seq} reached", "mission")
                elif ev.kind == "mission_done":
                    v.text(t_ns, LOG_LEVEL[6], ev.text or "Mission finished", "mission")
            self._events = len(f.ap.events)
            v.status(t_ns, mode=cmd.mode.label, armed=cmd.armed, mission_seq=f.ap.nav.current,
                     landed_state=LANDED[bool(cmd.landed)], failsafe=cmd.failsafe or "")
            v.setpoint(t_ns, {"north_sp_m": sp[0], "east_sp_m": sp[1], "up_sp_m": -sp[2],
                              "yaw_sp_deg": math.degrees(yaw_sp)})

    def close(self, report: dict | None = None) -> None:
        if report is not None:
            if self.sim_clock:  # (the machine's figures, not the flight's)
                report = {k: v for k, v in report.items() if k not in WALL_CLOCK_REPORT_KEYS}
            self.rec.write_report(report)
        self.rec.close()



def _source(data: bytes) -> tuple[int, int]:
    """(sysid, compid) of the datagram's first frame, from its header bytes."""
    return (data[5], data[6]) if data[0] == 0xFD else (data[3], data[4])


def _msgid(data: bytes) -> int:
    """The message id of the datagram's first frame, from its header bytes (MAVLink 2: 24 bits at 7..9,
    MAVLink 1: byte 5); -1 if it is not a frame."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | data[8] << 8 | data[9] << 16
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return -1
