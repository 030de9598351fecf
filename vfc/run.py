"""`vfc run`: the virtual flight controller as a long-running MAVLink vehicle, the way PX4 SITL is used.

Ports as PX4 SITL (px4-rc.mavlink): instance N binds 18570+N and sends to the GCS
port 14550 (QGC), and binds 14580+N and sends to the API port 14540+N (MAVSDK);
both also answer whoever talks to them. sysid 1+N. Sim time is paced to the wall
clock by the speed factor; link-loss timers run on wall time. Ctrl-C or SIGTERM
stop it cleanly.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import signal
import socket
import sys
import time
from dataclasses import replace
from pathlib import Path

GCS_BIND_BASE = 18570
GCS_PORT = 14550
API_BIND_BASE = 14580
API_PORT_BASE = 14540
DEFAULT_HOME = (47.397742, 8.545594, 488.0)


class RunError(Exception):
    """A bad invocation of `vfc run`: str() is the one-line reason (exit 2)."""


def prepare_run(args: argparse.Namespace):
    """Everything `vfc run` sets up before it opens its sockets: (flight, GCS addresses, signing key).
    Raises RunError for a bad option (vfc run prints it and exits 2)."""
    from sim import VehicleError, load_vehicle

    from .flight import Flight
    from .link.connection import load_signing_key, parse_address
    from .params import ParamError, ParamRegistry
    from sim.sensors import SensorProfileError

    from .estimator.onboard import choose_profile

    n = args.instance
    if not 0 <= n <= 249:  # sysid 1 + n within MAV_SYS_ID's 1-250
        raise RunError(f"--instance {n} must be 0-249")
    sysid = 1 + n
    try:
        vehicle = load_vehicle(args.vehicle)
        gcs = [parse_address(a) for a in args.gcs] if args.gcs else [("127.0.0.1", GCS_PORT)]
        for host, port in gcs:  # a host that cannot be resolved would fail every send, silently
            try:
                socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
            except (OSError, UnicodeError) as exc:
                raise ValueError(f"--gcs {host}:{port}: {getattr(exc, 'strerror', None) or exc}") from None
        key = load_signing_key(args.signing_key) if args.signing_key else None
    except (VehicleError, ValueError, OSError) as exc:
        raise RunError(str(exc)) from None
    from cliutil.paths import OutputError, check_output

    params = ParamRegistry()
    if args.params:
        p = Path(args.params)
        try:
            if p.exists():
                if not p.is_file():
                    raise OutputError(f"--params {p}: is not a regular file")
                for warning in params.load(p):
                    print(f"vfc run: {warning}", file=sys.stderr)
            else:
                check_output(p, "--params", keep_existing=False)
        except OutputError as exc:
            raise RunError(str(exc)) from None
        except OSError as exc:
            raise RunError(f"--params {p}: cannot read: {exc.strerror or exc}") from None
        except UnicodeDecodeError as exc:
            raise RunError(f"--params {p}: not a text parameter file ({exc.reason} at byte {exc.start})") from None
    if args.log:
        try:
            check_output(args.log, "--log", force=args.force, inputs=[args.params])
        except OutputError as exc:
            raise RunError(str(exc)) from None
    try:
        params.set("MAV_SYS_ID", sysid)
        sensors = choose_profile(args.sensors, params)
    except (ParamError, SensorProfileError) as exc:
        raise RunError(str(exc)) from None
    flight = Flight(vehicle, params, args.home, trace_hz=0.0, link_clock=time.monotonic, sensors=sensors,
                    sensor_seed=args.seed)
    for spec in args.fail or []:  # scripted faults, as `vfc fly --fail`: they fire once armed
        answer = flight.failures.check(spec.unit, spec.type, spec.instance, scripted=True)
        if answer.result != "accepted":
            raise RunError(f"--fail {spec.label}: {answer.text}")
        flight.failures.scripted.append(replace(spec))
    return flight, gcs, key


def _cmd(args: argparse.Namespace) -> int:
    from .flight import warm_up
    from .fly import sensor_name
    from .link.connection import Link
    from .link.endpoint import Endpoint

    try:
        flight, gcs, key = prepare_run(args)
    except RunError as exc:
        print(f"vfc run: {exc}", file=sys.stderr)
        return 2
    n = args.instance
    sysid = 1 + n
    vehicle = flight.vehicle
    warm_up(vehicle, copy.deepcopy(flight.sensing.cfg) if flight.sensing is not None else None)  # link not up yet
    try:
        links = [
            Link("gcs", ("0.0.0.0", GCS_BIND_BASE + n), gcs, sysid, signing_key=key, link_id=0),
            Link(
                "api",
                ("0.0.0.0", API_BIND_BASE + n),
                [("127.0.0.1", API_PORT_BASE + n)],
                sysid,
                signing_key=key,
                link_id=1,
            ),
        ]
    except OSError as exc:
        print(f"vfc run: cannot open the MAVLink ports for instance {n}: {exc}", file=sys.stderr)
        return 2
    endpoint = Endpoint(
        flight, links, sysid, instance=n, params_file=Path(args.params) if args.params else None
    )
    log = None
    if args.log or args.foxglove:
        from .flightlog import FlightLog

        live = None
        try:
            if args.foxglove:
                from logs.live import open_live

                live = open_live(args.foxglove, f"vfc sysid {sysid}")
            log = FlightLog(args.log, flight, link=f"udp:{GCS_BIND_BASE + n}", live=live)
        except (OSError, ValueError) as exc:
            print(f"vfc run: {exc}" if isinstance(exc, ValueError) else f"vfc run: --log {args.log}: {exc.strerror or exc}",
                  file=sys.stderr)
            if live is not None:
                live.close()
            endpoint.close()
            return 2
        for link in links:
            link.tap = log.tap
    stop = []

    def request_stop(signum, _frame) -> None:
        stop.append(signum)

    old = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    speed = "max" if math.isinf(args.speed) else f"{args.speed:g}x"
    print(
        f"vfc run: sysid {sysid}, {vehicle.name} at {args.home[0]:.7f},{args.home[1]:.7f},{args.home[2]:g}, "
        f"speed {speed}; sensors {sensor_name(flight.params)}; "
        f"GCS udp :{GCS_BIND_BASE + n} -> {', '.join(f'{h}:{p}' for h, p in gcs)}; "
        f"API udp :{API_BIND_BASE + n} -> 127.0.0.1:{API_PORT_BASE + n}"
        f"{'; signing on' if key else ''}"
        f"{f'; Foxglove {log.rec.live.url}' if log is not None and log.rec.live is not None else ''}",
        flush=True,
    )
    wall0 = time.perf_counter()
    try:
        flight.run(until=lambda f: bool(stop), pacer=link_pacer(args.speed, endpoint))
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        endpoint.close()
        if log is not None:
            log.close()
            if log.rec.live is not None:
                log.rec.live.close()
    wall = time.perf_counter() - wall0
    summary = {
        "sim_s": round(flight.t, 3),
        "wall_s": round(wall, 3),
        "rtf": round(flight.t / wall, 2) if wall else 0,
        **endpoint.stats(),
    }
    if not math.isinf(args.speed):
        summary["tick_lateness"] = {k: round(v, 3) for k, v in flight.pacer.stats().items()}
    print(f"vfc run: stopped: {json.dumps(summary)}", flush=True)
    return 0


def link_pacer(speed: float, endpoint):
    """A Pacer that spends its wait for the wall clock serving the MAVLink sockets: with data waiting
    and more than POLL_MARGIN_S to spare before the next tick it handles a few datagrams at once,
    so command ACKs and mission-item requests go out within a millisecond instead of at the next
    250 Hz service tick (a 500-item upload takes 4 ms per item otherwise). Never past the tick's
    time: what does not fit waits for the service tick. Lockstep (--speed max) never waits."""
    import select
    from dataclasses import dataclass

    from .clock import Pacer

    POLL_MARGIN_S = 5e-4
    POLL_DATAGRAMS = 4  # per link and pass: a flood costs at most a few hundred microseconds

    @dataclass
    class LinkPacer(Pacer):
        def wait(self, sim_t: float) -> None:
            if not self.lockstep:
                if self._t0 is None:
                    self.start(sim_t)
                target = self._t0 + (sim_t - self._sim0) / self.speed
                socks = [lk.sock for lk in endpoint.links]
                while True:
                    left = target - time.perf_counter() - POLL_MARGIN_S
                    if left <= 0 or not select.select(socks, [], [], left)[0]:
                        break
                    endpoint.poll(POLL_DATAGRAMS)
            super().wait(sim_t)

    return LinkPacer(speed)


def parse_home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT, got {text!r}") from None
    if not (abs(lat) <= 90 and abs(lon) <= 180 and math.isfinite(alt)):
        raise argparse.ArgumentTypeError(f"home {text!r} is out of range")
    return lat, lon, alt


def register(sub) -> None:
    from .fly import parse_fail_arg, parse_speed

    p = sub.add_parser(
        "run",
        help="run the vehicle as a MAVLink 2 endpoint for QGroundControl, MAVSDK and MAVProxy",
        description="Run plant + autopilot paced to the wall clock and speak MAVLink 2 over UDP as a PX4 "
        "quadrotor. Instance N: sysid 1+N; UDP :18570+N <-> GCS (default 127.0.0.1:14550) and "
        ":14580+N <-> 127.0.0.1:14540+N (MAVSDK), each also answering whoever talks to it. "
        "Ctrl-C stops.",
    )
    p.add_argument("--vehicle", default="f450", help="shipped vehicle name or TOML file (default f450)")
    p.add_argument(
        "--home",
        type=parse_home,
        default=DEFAULT_HOME,
        metavar="LAT,LON,ALT",
        help="home position, degrees and metres AMSL (default PX4 SITL's Zurich field)",
    )
    p.add_argument(
        "--instance", type=int, default=0, metavar="N", help="instance number (sysid 1+N, ports +N)"
    )
    p.add_argument(
        "--speed",
        type=parse_speed,
        default=1.0,
        metavar="X|max",
        help="simulated time per wall time (default 1; 'max' = as fast as possible)",
    )
    p.add_argument(
        "--gcs",
        action="append",
        metavar="HOST:PORT",
        help="ground station address(es) for the GCS link (default 127.0.0.1:14550; repeatable)",
    )
    p.add_argument(
        "--params",
        metavar="FILE",
        help="parameter file (QGC format): loaded at start if it exists, saved on every PARAM_SET "
        "(values updated in place: comments and lines vfc does not know are kept)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing --log file")
    from .estimator.onboard import add_sensor_option

    add_sensor_option(p)
    p.add_argument("--seed", type=int, default=0, help="seed for the sensor noise (default 0)")
    p.add_argument("--fail", type=parse_fail_arg, action="append", metavar="UNIT:TYPE[:N]@T[-T2]",
                   help="scripted failure, as vfc fly's: at T s of vehicle time once armed (or @item=N when "
                        "mission item N is reached), cleared at T2 if given; e.g. gps:off@30 (repeatable; not "
                        "gated by SYS_FAILURE_EN, see docs/failures.md)")
    p.add_argument("--log", metavar="FILE.mcap",
                   help="MCAP flight log from the vehicle side: every datagram both ways, plus the true state, "
                        "set-points, motor speeds, power, energy and load angles at 50 Hz")
    p.add_argument("--foxglove", metavar="[HOST:]PORT",
                   help="serve the vehicle's channels live to Foxglove (WebSocket, foxglove.sdk.v1): the same "
                        "channels and schemas as --log, on 127.0.0.1 unless HOST is given; port 0 picks one")
    p.add_argument(
        "--signing-key",
        metavar="FILE",
        help="MAVLink 2 signing key (32 bytes, 64 hex digits or a passphrase): sign everything sent "
        "and refuse unsigned messages other than RADIO_STATUS",
    )
    p.set_defaults(func=_cmd)
