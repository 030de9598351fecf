"""Failure injection: MAV_CMD_INJECT_FAILURE's catalogue, the faults a flight applies, and the detectors.

One `Failures` per Flight. `inject(unit, type, instance)` answers every request definitely
("accepted", "denied" or "unsupported" with a reason) and applies what it accepts:
sensor faults through the sensor suite's fault table (sim.sensors.faults), a stopped motor
as a zero command on the plant's input, a wrong or missing battery reading in the
autopilot's estimate. `tick()` runs at the navigator rate: scripted faults (`--fail`), the
motor-failure detector (FD_ACT_EN) and the estimator's health (position validity by
COM_POS_FS_EPH, GNSS fusion stopped, GNSS glitch), whose reactions are the commander's.
This module knows nothing of MAVLink: the link maps the answers onto MAV_RESULT.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from sim.layout import S_CRASHED, S_POS, S_QUAT, S_ROTOR, S_TIME, S_TOUCHDOWN_V
from sim.sensors import Fault
from sim.sensors.layout import G_TARR
from sim.sensors.suite import EARTH_RADIUS_M

# FAILURE_UNIT and FAILURE_TYPE (mavlink common.xml)
UNITS = {0: "gyro", 1: "accel", 2: "mag", 3: "baro", 4: "gps", 5: "optical_flow", 6: "vio", 7: "distance_sensor",
         8: "airspeed", 100: "battery", 101: "motor", 102: "servo", 103: "avoidance", 104: "rc_signal",
         105: "mavlink_signal", 106: "esc", 107: "traffic_avoidance"}
TYPES = {0: "ok", 1: "off", 2: "stuck", 3: "garbage", 4: "wrong", 5: "slow", 6: "delayed", 7: "intermittent",
         8: "drift"}
UNIT_OF = {v: k for k, v in UNITS.items()} | {"gnss": 4, "rangefinder": 7, "range": 7, "imu_gyro": 0}
TYPE_OF = {v: k for k, v in TYPES.items()}
# the pairs vfc applies (type 0, OK, clears any of these units); the README lists the same table
APPLIED: dict[int, frozenset[int]] = {
    0: frozenset({1, 2, 8}), 1: frozenset({1, 2, 8}), 2: frozenset({1, 2}), 3: frozenset({1, 2}), 4: frozenset({1, 2, 4, 5, 6, 7}),
    7: frozenset({1, 2}), 100: frozenset({1, 4}), 101: frozenset({1}),
}
SENSOR_KEY = {0: "gyro", 1: "accel", 2: "mag", 3: "baro", 4: "gnss", 7: "rng"}  # fault-table names
ESC_TIMEOUT_S = 0.3  # PX4 FailureDetector: an ESC reporting no rotation for this long is a failed motor
MOTOR_ACTIVE = 0.3   # the detector judges a motor only while commanded above this fraction of its top speed
HARD_LANDING_MS = 1.0  # touchdown faster than this (PX4's default land speed is 0.7 m/s) is a hard landing
GLITCH_RATIO = 1.0    # a GNSS position test ratio above 1: the gate rejected the fix
GNSS_TIMEOUT_S = 1.0  # no fix (or no compass sample) for this long: the sensor counts as lost


@dataclass
class Answer:
    result: str  # "accepted", "denied", "unsupported"
    text: str = ""


@dataclass
class Injected:
    """One applied fault, for the report, the logs and the time-axis marks."""

    t: float
    unit: str
    type: str
    instance: int
    source: str  # "mavlink" or "script"
    reaction: list[str] = field(default_factory=list)


@dataclass
class Scripted:
    """`--fail UNIT:TYPE[:INSTANCE]@T[-T2]` or `...@item=N`: inject at T (or item N reached), clear at T2."""

    unit: int
    type: int
    instance: int = 0
    t: float | None = None
    item: int | None = None
    t_end: float | None = None
    started: float | None = None
    done: bool = False

    @property
    def label(self) -> str:
        inst = f":{self.instance}" if self.instance else ""
        when = f"item={self.item}" if self.item is not None else f"{self.t:g}"
        end = f"-{self.t_end:g}" if self.t_end is not None else ""
        return f"{UNITS[self.unit]}:{TYPES[self.type]}{inst}@{when}{end}"


_SPEC = re.compile(r"^([a-z_]+|\d+):([a-z]+|\d+)(?::(\d+))?@(?:item=(\d+)|(\d+(?:\.\d*)?)(?:-(\d+(?:\.\d*)?))?)$")


def parse_fail(text: str) -> Scripted:
    """Parse a --fail spec; raises ValueError with a one-line reason."""
    m = _SPEC.match(text.strip().lower())
    if not m:
        raise ValueError(f"--fail {text!r}: expected UNIT:TYPE[:INSTANCE]@T[-T2] or UNIT:TYPE[:INSTANCE]@item=N "
                         f"(e.g. gps:off@30, motor:off:1@item=3)")
    unit_s, type_s, inst, item, t, t_end = m.groups()
    unit = int(unit_s) if unit_s.isdigit() else UNIT_OF.get(unit_s)
    ftype = int(type_s) if type_s.isdigit() else TYPE_OF.get(type_s)
    if unit not in UNITS:
        raise ValueError(f"--fail {text!r}: unknown unit {unit_s!r} (choose from {', '.join(UNITS.values())})")
    if ftype not in TYPES:
        raise ValueError(f"--fail {text!r}: unknown type {type_s!r} (choose from {', '.join(TYPES.values())})")
    if ftype != 0 and ftype not in APPLIED.get(unit, ()):
        raise ValueError(f"--fail {text!r}: {UNITS[unit]} {TYPES[ftype]} is not supported (see docs/failures.md)")
    s = Scripted(unit, ftype, int(inst or 0), None if t is None else float(t), None if item is None else int(item),
                 None if t_end is None else float(t_end))
    if s.t_end is not None and s.t_end <= s.t:
        raise ValueError(f"--fail {text!r}: the end time must be after the start")
    return s


class Failures:
    def __init__(self, flight):
        self.flight = flight
        self.params = flight.params
        self.n_motors = len(flight.ap.motor)
        self.motor_mask = np.ones(self.n_motors)  # 0.0 for a stopped motor: the plant's input is zeroed
        self.battery: str | None = None  # None, "off" or "wrong"
        self.injected: list[Injected] = []
        self.scripted: list[Scripted] = []
        self.active: dict[tuple[int, int], int] = {}  # (unit, instance) -> type
        self._esc_dead_since: dict[int, float] = {}
        self.motor_failed: set[int] = set()
        self.position_valid = True
        self._was_valid = False
        self._gnss_fusing = False
        self._glitch = False
        self._mag_lost = False
        self._resets = 0
        self.impact_speed: float | None = None

    # ---- the catalogue ------------------------------------------------------------------
    def check(self, unit: int, ftype: int, instance: int, scripted: bool = False) -> Answer:
        """Whether a request would be applied, without applying it. A scripted fault (`--fail`: the
        operator asked on the command line) is not gated by SYS_FAILURE_EN, which guards the link."""
        if not scripted and not self.params.get("SYS_FAILURE_EN"):
            return Answer("denied", "Failure injection disabled by SYS_FAILURE_EN param.")
        name = UNITS.get(unit, f"unit {unit}")
        if unit not in APPLIED or (ftype != 0 and ftype not in APPLIED[unit]):
            what = TYPES.get(ftype, f"type {ftype}")
            return Answer("unsupported", f"Failure injection: {name} {what} is not supported")
        if unit in SENSOR_KEY:
            sensing = self.flight.sensing
            if sensing is None:
                return Answer("unsupported", f"Failure injection: {name} needs simulated sensors (--sensors default)")
            if unit == 7 and not sensing.cfg.rng.enabled:
                return Answer("unsupported", "Failure injection: this sensor profile has no range finder")
            if instance > 1:
                return Answer("denied", f"Failure injection: there is no {name} {instance}")
        elif unit == 101 and instance > self.n_motors:
            return Answer("denied", f"Failure injection: there is no motor {instance} (1-{self.n_motors})")
        elif unit == 100 and (instance > 1 or self.flight.vehicle.battery is None):
            return Answer("denied", "Failure injection: there is no such battery")
        return Answer("accepted")

    def inject(self, unit: float, ftype: float, instance: float = 0.0, source: str = "mavlink") -> Answer:
        """Apply a request (MAV_CMD_INJECT_FAILURE's param1..3 or a scripted fault) or say why not."""
        if not all(math.isfinite(v) and float(v).is_integer() and v >= 0 for v in (unit, ftype, instance)):
            return Answer("denied", "Failure injection: unit, type and instance must be non-negative integers")
        unit, ftype, instance = int(unit), int(ftype), int(instance)
        answer = self.check(unit, ftype, instance, scripted=source == "script")
        if answer.result != "accepted":
            return answer
        t = float(self.flight.x[S_TIME])
        self._apply(unit, ftype, instance, t)
        rec = Injected(t, UNITS[unit], TYPES[ftype], instance, source)
        self.injected.append(rec)
        inst = f" {instance}" if instance else ""
        self.flight.ap.commander.say(t, f"Failure injected: {UNITS[unit]}{inst} {TYPES[ftype]}", 4)
        return answer

    def _apply(self, unit: int, ftype: int, instance: int, t: float) -> None:
        for k in [k for k in self.active if k[0] == unit and (instance == 0 or k[1] in (0, instance))]:
            del self.active[k]
        if ftype != 0:
            self.active[(unit, instance)] = ftype
        if unit in SENSOR_KEY:
            self.flight.sensing.sensors.faults.set(SENSOR_KEY[unit], self._sensor_fault(unit, ftype, t))
        elif unit == 101:
            idx = range(self.n_motors) if instance == 0 else (instance - 1,)
            for i in idx:
                self.motor_mask[i] = 0.0 if ftype == 1 else 1.0
                if ftype == 0:
                    self.motor_failed.discard(i)
                    self._esc_dead_since.pop(i, None)
        elif unit == 100:
            self.battery = {0: None, 1: "off", 4: "wrong"}[ftype]

    def _sensor_fault(self, unit: int, ftype: int, t: float) -> Fault | None:
        if ftype == 0:
            return None
        if ftype == 1:
            return Fault("off")
        if ftype == 2:
            return Fault("stuck")
        if ftype == 8:  # IMU drift: a bias growing at VFC_FAIL_GYR_DRF / VFC_FAIL_ACC_DRF on every axis
            rate = self.params.get("VFC_FAIL_GYR_DRF" if unit == 0 else "VFC_FAIL_ACC_DRF")
            return Fault("offset", (0.0, 0.0, 0.0), (rate, rate, rate), t)
        if ftype == 5:  # GNSS slow: fixes at VFC_FAIL_GPS_HZ
            return Fault("slow", period=1.0 / self.params.get("VFC_FAIL_GPS_HZ"))
        if ftype == 6:  # GNSS delayed: every fix VFC_FAIL_GPS_DLY late (on the receiver's next arrival)
            return Fault("delayed", period=self.params.get("VFC_FAIL_GPS_DLY"))
        if ftype == 7:  # GNSS intermittent: VFC_FAIL_GPS_GAP s of fixes, then as long without
            return Fault("intermittent", t0=t, period=self.params.get("VFC_FAIL_GPS_GAP"))
        # GNSS wrong: the fix jumps VFC_FAIL_GPS_JMP metres north, then drifts VFC_FAIL_GPS_DRF m/s north
        deg = math.degrees(1.0 / EARTH_RADIUS_M)
        return Fault("offset", (self.params.get("VFC_FAIL_GPS_JMP") * deg,),
                     (self.params.get("VFC_FAIL_GPS_DRF") * deg,), t)

    def battery_reading(self, soc: float, voltage: float) -> tuple[float, float]:
        """What the battery monitor reports: the truth, a false charge (WRONG), or nothing (OFF)."""
        if self.battery is None:
            return soc, voltage
        if self.battery == "off":
            return math.nan, math.nan
        return self.params.get("VFC_FAIL_BAT_REM"), voltage

    def battery_view(self, b: dict) -> dict:
        """The plant's battery figures (sim Plant.battery) as the monitor reports them to clients
        (BATTERY_STATUS, SYS_STATUS): the false charge under WRONG; no battery at all under OFF."""
        if self.battery is None:
            return b
        soc, volt = self.battery_reading(b["soc"], b["voltage_v"])
        out = {**b, "soc": soc, "voltage_v": volt}
        if self.battery == "off":
            out.update(ocv_v=math.nan, current_a=math.nan, power_w=0.0)
        return out

    # ---- periodic: scripts, detectors, estimator health ------------------------------------
    def tick(self) -> None:
        f = self.flight
        t = float(f.x[S_TIME])
        for s in self.scripted:
            if s.done:
                continue
            if s.started is None:
                due = (s.item is not None and f.ap.nav.last_reached >= s.item) or (s.t is not None and t >= s.t)
                if due and f.ap.commander.armed:
                    s.started = t
                    answer = self.inject(s.unit, s.type, s.instance, source="script")
                    if answer.result != "accepted":
                        f.ap.commander.say(t, answer.text, 4)
                        s.done = True
                    if s.t_end is None:
                        s.done = True
            elif s.t_end is not None and t >= s.t_end:
                self.inject(s.unit, 0, s.instance, source="script")
                s.done = True
        self._motor_detector(t)
        self._crash_detector(t)
        if f.sensing is not None:
            self._estimator_health(t)

    def _note(self, text: str) -> None:
        """Attach a reaction to the latest fault (the report lists each fault with what followed)."""
        if self.injected:
            self.injected[-1].reaction.append(f"{self.flight.t:.2f} s: {text}")

    def _crash_detector(self, t: float) -> None:
        """The plant reports an impact above the crash speed: the commander records the crash and stops
        the motors (a wrecked airframe on its side is not flown on; PX4 locks down after an attitude
        failure on the ground)."""
        f = self.flight
        c = f.ap.commander
        if self.impact_speed is not None or not f.x[S_CRASHED]:
            return
        self.impact_speed = float(f.x[S_TOUCHDOWN_V])
        if not c.crashed:
            c.crashed = True
            c.crash_reason = f"impact at {self.impact_speed:.1f} m/s"
        c.say(t, f"Crash detected: {c.crash_reason}", 0)
        self._note(f"crash: {c.crash_reason}")
        if c.armed:
            c.disarm(force=True, reason="Disarmed: crash")

    def _motor_detector(self, t: float) -> None:
        """FD_ACT_EN: a motor commanded to spin whose ESC reports it below half its command is failed
        after ESC_TIMEOUT_S (PX4 flags an ESC that stops reporting rotation); then COM_ACT_FAIL_ACT."""
        f = self.flight
        c = f.ap.commander
        if not self.params.get("FD_ACT_EN") or not c.armed or c.landed:
            self._esc_dead_since.clear()
            return
        w_max = f.vehicle.rotors.w_max
        for i, cmd in enumerate(f.ap.motor):
            if i in self.motor_failed:
                continue
            spinning = f.x[S_ROTOR + i]
            if cmd > MOTOR_ACTIVE * w_max and spinning < 0.5 * cmd:
                since = self._esc_dead_since.setdefault(i, t)
                if t - since >= ESC_TIMEOUT_S:
                    self.motor_failed.add(i)
                    c.on_motor_failure(i + 1)
                    self._note(f"motor {i + 1} failure detected")
            else:
                self._esc_dead_since.pop(i, None)

    def _estimator_health(self, t: float) -> None:
        """Position validity the PX4 way (EKF2_NOAID_TOUT, then COM_POS_FS_EPH with x2.5 hysteresis),
        GNSS fusion stopped/started, and a GNSS glitch (fixes rejected by the position gate)."""
        f = self.flight
        c = f.ap.commander
        ekf = f.sensing.ekf
        last = f.sensing.last_fix
        if last is not None and t - last[G_TARR] > GNSS_TIMEOUT_S:
            f.sensing.last_fix = None  # a silent receiver: GPS_RAW_INT reports no GPS, as PX4's does
        mag_t = f.sensing.last_mag_time
        mag_lost = mag_t is not None and t - mag_t > GNSS_TIMEOUT_S
        if mag_lost and not self._mag_lost and c.armed:  # PX4's health report; flight goes on, heading on gyros
            c.say(t, "Compass Sensor 0 missing", 4)
            self._note("compass lost: heading held on the gyros")
        self._mag_lost = mag_lost
        st = ekf.status
        if st.resets != self._resets:  # EKF2's resets after a fusion timeout: in the report, as PX4 logs them
            self._resets = st.resets
            self._note(f"estimator reset: {st.last_reset}")
        eph = ekf.pos_h_sigma if st.tilt_aligned else math.inf
        limit = self.params.get("COM_POS_FS_EPH")
        if self.position_valid:
            valid = ekf.local_position_valid and eph <= 2.5 * limit
        else:
            valid = ekf.local_position_valid and eph <= limit
        if valid:
            self._was_valid = True
        fusing = st.gnss_fusing and ekf.t_delayed - st.last_aid_t < 1.0
        if self._was_valid and fusing != self._gnss_fusing and c.armed:
            text = "GNSS data fusion started" if fusing else "GNSS data fusion stopped"
            c.say(t, text, 6 if fusing else 4)
            self._note(text)
        self._gnss_fusing = fusing
        glitch = st.gnss_fusing and st.pos_test_ratio > GLITCH_RATIO
        if glitch and not self._glitch:
            text = f"GPS glitch: position rejected (test ratio {st.pos_test_ratio:.1f})"
            c.say(t, text, 4)
            self._note(text)
        self._glitch = glitch
        if self._was_valid and valid != self.position_valid:
            self.position_valid = valid
            c.position_valid = valid
            if valid:
                c.say(t, "Position estimate valid again", 6)
                self._note("position valid again")
            else:
                reaction = c.on_position_lost()
                self._note(f"position invalid (eph {eph:.1f} m, drift {self.drift():.2f} m): {reaction}")

    def unhealthy(self) -> set[str]:
        """The units the health report shows failed: an active sensor or battery fault, a detected motor
        failure, and GNSS while the estimator is not fusing it or the position is invalid."""
        out = {UNITS[u] for (u, _), t in self.active.items() if u in SENSOR_KEY or u == 100}
        if self.motor_failed:
            out.add("motor")
        if self._was_valid and (not self._gnss_fusing or not self.position_valid):
            out.add("gps")
        return out

    def drift(self) -> float:
        """Horizontal distance between the estimate and the truth now, m (ground truth for the report)."""
        f = self.flight
        if f.sensing is None:
            return 0.0
        p = f.sensing.ekf.pos
        return math.hypot(p[0] - f.x[S_POS], p[1] - f.x[S_POS + 1])

    def outcome(self) -> dict:
        """How the flight ended, from the plant (the truth): crashed, landed hard, landed, or flying."""
        f = self.flight
        v = f.touchdown_speed if self.impact_speed is None else self.impact_speed
        if f.crashed:
            what = "crashed"
        elif f.ap.commander.landed and f.ap.commander.took_off:
            what = "landed hard" if v > HARD_LANDING_MS else "landed"
        else:
            what = "in the air" if not f.ap.commander.landed else "on the ground"
        out = {"result": what, "touchdown_speed_ms": round(v, 3), "crash_reason": f.ap.commander.crash_reason}
        if f.sensing is not None:  # what the estimator believes against the truth, at the end
            q = f.x[S_QUAT:S_QUAT + 4]
            true_yaw = math.atan2(2 * (q[1] * q[2] + q[0] * q[3]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
            err = (f.est().yaw - true_yaw + math.pi) % (2 * math.pi) - math.pi
            out["position_error_m"] = round(self.drift(), 3)
            out["heading_error_deg"] = round(math.degrees(err), 2)
        return out

    def summary(self) -> list[dict]:
        """Each fault with its time and what followed, for the report."""
        return [{"t": round(r.t, 3), "unit": r.unit, "type": r.type, "instance": r.instance, "source": r.source,
                 "reaction": r.reaction} for r in self.injected]


def format_failures(report: dict) -> list[str]:
    """The report's failure lines: each fault with its time and the reactions, then the outcome."""
    if "failures" not in report:
        return []
    lines = ["Failures:"]
    for r in report["failures"]:
        inst = f" {r['instance']}" if r["instance"] else ""
        lines.append(f"  {r['t']:8.2f} s  {r['unit']}{inst} {r['type']} ({r['source']})")
        lines.extend(f"             -> {text}" for text in r["reaction"])
    o = report["outcome"]
    extra = f", {o['crash_reason']}" if o["crash_reason"] else ""
    if "position_error_m" in o:
        extra += f"; estimate vs truth at the end: {o['position_error_m']:.2f} m, heading {o['heading_error_deg']:+.1f} deg"
    lines.append(f"  outcome: {o['result']} (touchdown {o['touchdown_speed_ms']:.2f} m/s{extra})")
    return lines
