"""The channels Foxglove's panels show, for one vehicle, from whichever side records.

Map (foxglove.LocationFix, foxglove.GeoJSON route), 3D (foxglove.FrameTransform map -> base_link,
foxglove.PoseInFrame, foxglove.SceneUpdate with a vehicle model on base_link and the mission route in map),
Log (foxglove.Log: the vehicle's texts, and mode changes by name, arming, mission items, landed state and
failsafes), and plot-ready JSON: /vehicle/state (mode name, armed, mission item, landed state, failsafe),
/vehicle/attitude (roll, pitch, yaw in degrees, altitude up) and /vehicle/setpoint (degrees and metres up).
The foxglove.* messages are built with foxglove-sdk's own classes, so their schemas are the official ones.

A ground log feeds this from MAVLink (logs.writer), a vehicle log from the autopilot's state (vfc.flightlog):
same topics, same frames, so one Foxglove layout serves both and the live view. Axes: ENU world, FLU body
(logs.enu). Every stamp is the vehicle time the caller passes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    GeoJson,
    LinePrimitive,
    LinePrimitiveLineType,
    LocationFix,
    Log,
    LogLevel,
    Point3,
    Pose,
    PoseInFrame,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from . import geodesy
from .enu import ned_frd_to_enu_flu, quat_to_euler

TF_PERIOD_NS = 33_000_000  # /vehicle/tf and /vehicle/attitude at most 30 Hz of vehicle time
POSE_PERIOD_NS = 100_000_000  # /vehicle/pose and /vehicle/gps at 10 Hz
STATE_PERIOD_NS = 1_000_000_000  # /vehicle/state at least once a second, and on every change
SCENE_PERIOD_NS = 5_000_000_000  # the scene again every 5 s: a live client that joins late gets it
ARM_M = 0.25  # the model's arm length when the vehicle file does not say

# MAV_SEVERITY 0..7 -> foxglove.LogLevel
LOG_LEVEL = (LogLevel.Fatal, LogLevel.Fatal, LogLevel.Fatal, LogLevel.Error, LogLevel.Warning, LogLevel.Info,
             LogLevel.Info, LogLevel.Debug)

Emit = Callable[[str, Any, int, Any], None]  # (topic, foxglove message class or JSON title, t_ns, message)


@dataclass(frozen=True)
class Names:
    """Topics and frame ids of one vehicle: the first one seen gets the plain names."""

    prefix: str
    base: str

    def topic(self, leaf: str) -> str:
        return f"{self.prefix}/{leaf}"

    @staticmethod
    def of(sysid: int, primary: bool) -> "Names":
        return Names("/vehicle", "base_link") if primary else Names(f"/vehicle/{sysid}", f"base_link_{sysid}")


def stamp(t_ns: int) -> Timestamp:
    return Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


STATE_SCHEMA = {"title": "vfc.VehicleState", "type": "object", "properties": {
    "mode": {"type": "string"}, "armed": {"type": "boolean"}, "mission_seq": {"type": "integer"},
    "landed_state": {"type": "string"}, "failsafe": {"type": "string"}}}
ATTITUDE_SCHEMA = {"title": "vfc.AttitudeDeg", "type": "object", "properties": {
    k: {"type": "number"} for k in ("roll_deg", "pitch_deg", "yaw_deg", "alt_up_m", "north_m", "east_m",
                                    "speed_m_s")}}
SETPOINT_SCHEMA = {"title": "vfc.SetpointDeg", "type": "object", "additionalProperties": {"type": "number"}}
JSON_SCHEMAS = {s["title"]: s for s in (STATE_SCHEMA, ATTITUDE_SCHEMA, SETPOINT_SCHEMA)}


class Viewer:
    """One vehicle's viewer channels. `emit` writes a message (the recorder holds its lock meanwhile)."""

    def __init__(self, emit: Emit, names: Names, arm_m: float = ARM_M):
        self.emit = emit
        self.names = names
        self.arm_m = arm_m
        self.home: tuple[float, float, float] | None = None
        self.origin: tuple[float, float, float] | None = None  # the map frame's home (the first vehicle's)
        self.route: list[tuple[float, float, float]] = []  # (lat, lon, alt up from home) of the plan
        self.route_name = ""
        self.pos: tuple[float, float, float] | None = None  # ENU in map
        self.vel = (0.0, 0.0, 0.0)
        self.q: tuple[float, float, float, float] | None = None  # ENU/FLU (w, x, y, z)
        self.q_ned = (1.0, 0.0, 0.0, 0.0)  # NED/FRD, for the angles in degrees as MAVLink reads them
        self.state = {"mode": "", "armed": False, "mission_seq": -1, "landed_state": "", "failsafe": ""}
        self._last = {"tf": -TF_PERIOD_NS, "pose": -POSE_PERIOD_NS, "gps": -POSE_PERIOD_NS,
                      "state": -STATE_PERIOD_NS, "scene": None}
        self._scene_dirty = True

    # ---- inputs ---------------------------------------------------------------------------------
    def set_home(self, lat: float, lon: float, alt: float, origin: tuple[float, float, float] | None = None) -> None:
        self.home = (lat, lon, alt)
        self.origin = origin or self.origin or self.home
        self._scene_dirty = True

    def set_route(self, points: list[tuple[float, float, float]], name: str, t_ns: int) -> None:
        """The planned route: (lat, lon, alt above home) of each positioned item; drawn on the Map at once and
        in 3D once home is known."""
        self.route, self.route_name = points, name
        if points:
            geo = {"type": "Feature", "properties": {"name": name},
                   "geometry": {"type": "LineString", "coordinates": [[lon, lat] for lat, lon, _ in points]}}
            self.emit(self.names.topic("mission"), GeoJson, t_ns, GeoJson(geojson=json.dumps(geo)))
        self._scene_dirty = True

    def _offset(self) -> tuple[float, float, float]:
        """Home in the map frame (ENU about the first vehicle's home), so several vehicles share one map."""
        if self.home is None or self.origin is None or self.origin == self.home:
            return 0.0, 0.0, 0.0
        n, e, u = geodesy.global_to_local(self.origin, *self.home)
        return e, n, u

    def position_ned(self, t_ns: int, n: float, e: float, d: float,
                     vel_ned: tuple[float, float, float] | None = None) -> None:
        ox, oy, oz = self._offset()
        self.pos = (e + ox, n + oy, -d + oz)
        if vel_ned is not None:
            self.vel = (vel_ned[1], vel_ned[0], -vel_ned[2])
        self._transform(t_ns)

    def attitude_ned(self, t_ns: int, q_ned_frd: tuple[float, float, float, float]) -> None:
        self.q_ned = q_ned_frd
        self.q = ned_frd_to_enu_flu(q_ned_frd)
        self._transform(t_ns)

    def fix(self, t_ns: int, lat: float, lon: float, alt: float, vel_ned: tuple[float, float, float] | None = None,
            heading_rad: float | None = None, throttle: bool = False) -> None:
        """A LocationFix (frame base_link): degrees, metres AMSL, ENU velocity, heading clockwise from north."""
        if throttle and t_ns - self._last["gps"] < POSE_PERIOD_NS:
            return
        self._last["gps"] = t_ns
        v = vel_ned if vel_ned is not None else (self.vel[1], self.vel[0], -self.vel[2])
        self.emit(self.names.topic("gps"), LocationFix, t_ns, LocationFix(
            timestamp=stamp(t_ns), frame_id=self.names.base, latitude=lat, longitude=lon, altitude=alt,
            position_covariance=[0.0] * 9, heading=heading_rad,
            velocity=Vector3(x=v[1], y=v[0], z=-v[2])))

    def status(self, t_ns: int, **changes: Any) -> None:
        """Update mode / armed / mission_seq / landed_state / failsafe: a Log entry per change that matters,
        /vehicle/state on any change and at least once a second."""
        changed = False
        for key, value in changes.items():
            if value is None or self.state.get(key) == value:
                continue
            old, self.state[key] = self.state.get(key), value
            changed = True
            text = _change_text(key, old, value)
            if text:
                self.text(t_ns, LogLevel.Warning if key == "failsafe" else LogLevel.Info, text, "vehicle")
        if changed or t_ns - self._last["state"] >= STATE_PERIOD_NS:
            self._last["state"] = t_ns
            self.emit(self.names.topic("state"), "vfc.VehicleState", t_ns, dict(self.state))

    def text(self, t_ns: int, level: LogLevel, message: str, name: str) -> None:
        self.emit(self.names.topic("log"), Log, t_ns, Log(timestamp=stamp(t_ns), level=level, message=message,
                                                          name=name))

    def setpoint(self, t_ns: int, values: dict[str, float]) -> None:
        self.emit(self.names.topic("setpoint"), "vfc.SetpointDeg", t_ns, values)

    # ---- outputs --------------------------------------------------------------------------------
    def _transform(self, t_ns: int) -> None:
        if self.pos is None or self.q is None or t_ns - self._last["tf"] < TF_PERIOD_NS:
            return
        self._last["tf"] = t_ns
        (x, y, z), (qw, qx, qy, qz) = self.pos, self.q
        translation, rotation = Vector3(x=x, y=y, z=z), Quaternion(x=qx, y=qy, z=qz, w=qw)
        ts = stamp(t_ns)
        self.emit(self.names.topic("tf"), FrameTransform, t_ns, FrameTransform(
            timestamp=ts, parent_frame_id="map", child_frame_id=self.names.base, translation=translation,
            rotation=rotation))
        roll, pitch, yaw = quat_to_euler(self.q_ned)  # NED/FRD 3-2-1: yaw clockwise from north
        self.emit(self.names.topic("attitude"), "vfc.AttitudeDeg", t_ns, {
            "roll_deg": math.degrees(roll), "pitch_deg": math.degrees(pitch), "yaw_deg": math.degrees(yaw),
            "alt_up_m": z, "north_m": y, "east_m": x,
            "speed_m_s": math.sqrt(sum(v * v for v in self.vel))})
        if t_ns - self._last["pose"] >= POSE_PERIOD_NS:
            self._last["pose"] = t_ns
            self.emit(self.names.topic("pose"), PoseInFrame, t_ns, PoseInFrame(
                timestamp=ts, frame_id="map", pose=Pose(position=translation, orientation=rotation)))
        last = self._last["scene"]
        if self._scene_dirty or last is None or t_ns - last >= SCENE_PERIOD_NS:
            self.scene(t_ns)

    def scene(self, t_ns: int) -> None:
        """The vehicle model on its base frame and the route in map, as one SceneUpdate."""
        self._last["scene"] = t_ns
        self._scene_dirty = False
        ts = stamp(t_ns)
        entities = [_vehicle_model(ts, self.names.base, self.arm_m)]
        if self.route and self.home is not None:
            ox, oy, oz = self._offset()
            xyz = []
            for lat, lon, up in self.route:
                n, e = geodesy.project(self.home[0], self.home[1], lat, lon)
                xyz.append((e + ox, n + oy, up + oz))
            pts = [Point3(x=x, y=y, z=z) for x, y, z in xyz]
            orange = Color(r=1.0, g=0.55, b=0.0, a=1.0)
            entities.append(SceneEntity(
                timestamp=ts, frame_id="map", id=f"{self.names.prefix}/route",
                lines=[LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.15, points=pts,
                                     color=orange)],
                spheres=[SpherePrimitive(pose=Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(w=1.0)),
                                         size=Vector3(x=0.6, y=0.6, z=0.6), color=orange) for x, y, z in xyz]))
        self.emit(self.names.topic("scene"), SceneUpdate, t_ns, SceneUpdate(entities=entities))


def _vehicle_model(ts: Timestamp, frame: str, arm: float) -> SceneEntity:
    """A quadrotor drawn from primitives in its FLU body frame: two crossed arms, four rotor discs, a body and
    a red arrow along the nose (+x)."""
    grey, dark, red = Color(r=0.6, g=0.6, b=0.65, a=1.0), Color(r=0.15, g=0.15, b=0.2, a=0.8), \
        Color(r=0.9, g=0.1, b=0.1, a=1.0)
    c45 = math.sqrt(0.5)
    arms = [CubePrimitive(pose=Pose(position=Vector3(), orientation=Quaternion(z=s * math.sin(math.pi / 8),
                                                                              w=math.cos(math.pi / 8))),
                          size=Vector3(x=2 * arm, y=0.03, z=0.02), color=grey) for s in (1.0, -1.0)]
    arms.append(CubePrimitive(pose=Pose(position=Vector3(), orientation=Quaternion(w=1.0)),
                              size=Vector3(x=0.12, y=0.08, z=0.05), color=grey))
    rotors = [CylinderPrimitive(pose=Pose(position=Vector3(x=sx * arm * c45, y=sy * arm * c45, z=0.03),
                                          orientation=Quaternion(w=1.0)),
                                size=Vector3(x=0.6 * arm, y=0.6 * arm, z=0.01), bottom_scale=1.0, top_scale=1.0,
                                color=dark) for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1))]
    nose = ArrowPrimitive(pose=Pose(position=Vector3(), orientation=Quaternion(w=1.0)), shaft_length=arm,
                          shaft_diameter=0.02, head_length=0.06, head_diameter=0.05, color=red)
    return SceneEntity(timestamp=ts, frame_id=frame, id=f"{frame}/model", frame_locked=True, cubes=arms,
                       cylinders=rotors, arrows=[nose])


def _change_text(key: str, old: Any, new: Any) -> str:
    if key == "mode":
        return f"Mode: {new}" + (f" (was {old})" if old else "")
    if key == "armed":
        return "Armed" if new else "Disarmed"
    if key == "landed_state":
        return f"Landed state: {new}" if old else ""
    if key == "failsafe":
        return f"Failsafe: {new}" if new else "Failsafe cleared"
    if key == "mission_seq":
        return f"Mission item {new} is current" if new >= 0 else ""
    return ""
