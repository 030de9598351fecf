"""The largest steady wind the shipped F450 holds within 1 m, against the wind at which its tilt limit is reached.

The vehicle hovers at 10 m in Hold; the wind ramps up to W over 10 s and blows for 40 s more. It holds
W if the horizontal offset over the last 10 s stays within 1 m. W is searched by bisection. The
prediction solves the plant's force balance at MPC_TILTMAX_AIR (body drag c_d W plus rotor drag
c_r sum(w) times the in-plane air speed, thrust 4 k_T w^2 at the home's ISA density): the wind at which
holding position needs exactly the tilt limit. Prints a table, then one JSON line.

    python benchmarks/wind_hold.py [--tolerance M_S]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from sim import load_vehicle
from sim.layout import P_KT, P_WIND
from vfc.flight import Flight
from vfc.params import ParamRegistry

HOLD_RADIUS_M = 1.0


def tilt_limit_wind(vehicle, kt: float, tilt_deg: float, g: float = 9.81) -> float:
    """Wind speed whose steady hold needs exactly `tilt_deg` of tilt (plant's drag and thrust model)."""
    th = math.radians(tilt_deg)
    s, c = math.sin(th), math.cos(th)
    cd, cr, m = vehicle.linear_drag, vehicle.rotors.rotor_drag, vehicle.mass
    # x: T s = cd W + cr 4w W c^2 ; z: T c + cr 4w W c s = m g ; T = 4 kt w^2.  Solve for w by bisection.
    def residual(w):
        t = 4 * kt * w * w
        wind = t * s / (cd + cr * 4 * w * c * c)
        return t * c + cr * 4 * w * wind * c * s - m * g, wind
    lo, hi = 1.0, vehicle.rotors.w_max * 3
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if residual(mid)[0] < 0 else (lo, mid)
    return residual(lo)[1]


def holds(wind: float) -> tuple[bool, float, float]:
    """(held within 1 m, offset over the last 10 s, mean tilt there) for a wind of `wind` m/s."""
    f = Flight(load_vehicle("f450"), ParamRegistry())
    f.start_airborne(10.0)
    f.run(t_max=2.0)
    for k in range(1, 11):  # a 10 s ramp, so the test is the steady hold, not the gust
        f.plant.params[P_WIND] = wind * k / 10
        f.run(t_max=2.0 + k)
    f.run(t_max=52.0)
    tr = f.trace.as_dict()
    last = tr["t"] > 42.0
    off = float(np.hypot(tr["x"], tr["y"])[last].max())
    tilt = np.degrees(np.arccos(np.cos(tr["roll"]) * np.cos(tr["pitch"])))[last]
    crashed = f.crashed or not np.all(np.isfinite(tr["x"]))
    return (off <= HOLD_RADIUS_M and not crashed), off, float(tilt.mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tolerance", type=float, default=0.25, help="bisection tolerance, m/s (default 0.25)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    v = load_vehicle("f450")
    probe = Flight(v, ParamRegistry())
    tilt_max = probe.params.get("MPC_TILTMAX_AIR")
    predicted = tilt_limit_wind(v, probe.plant.params[P_KT], tilt_max)
    rows = []
    lo, hi = 0.0, None
    w = 5.0
    while hi is None:  # bracket: double until it no longer holds
        ok, off, tilt = holds(w)
        rows.append((w, ok, off, tilt))
        if ok:
            lo, w = w, w * 1.5
        else:
            hi = w
        if w > 80:
            break
    while hi is not None and hi - lo > args.tolerance:
        mid = 0.5 * (lo + hi)
        ok, off, tilt = holds(mid)
        rows.append((mid, ok, off, tilt))
        lo, hi = (mid, hi) if ok else (lo, mid)
    print(f"F450 as shipped (body drag {v.linear_drag} N/(m/s), rotor drag {v.rotors.rotor_drag:g} N/(rad/s m/s)),"
          f" hover at 10 m in Hold, MPC_TILTMAX_AIR {tilt_max:g} deg")
    print(f"{'wind m/s':>9} {'held':>5} {'offset m':>9} {'tilt deg':>9}")
    for w, ok, off, tilt in sorted(rows):
        print(f"{w:9.2f} {'yes' if ok else 'no':>5} {off:9.3f} {tilt:9.1f}")
    ratio = lo / predicted
    print(f"largest wind held within {HOLD_RADIUS_M:g} m: {lo:.2f} m/s; wind at the tilt limit (force balance):"
          f" {predicted:.2f} m/s; ratio {ratio:.3f} (target within 10 %)")
    print(json.dumps({"benchmark": "wind_hold", "vehicle": "f450", "max_wind_held_m_s": round(lo, 3),
                      "tilt_limit_wind_m_s": round(predicted, 3), "ratio": round(ratio, 4),
                      "tilt_max_deg": tilt_max, "hold_radius_m": HOLD_RADIUS_M,
                      "wall_s": round(time.perf_counter() - t0, 1)}))


if __name__ == "__main__":
    main()
