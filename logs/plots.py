"""`log plot`: PNG figures of a flight like the seeds' (altitude, XY track with the planned path, 3D
trajectory, Euler angles, velocity and speed, power, energy, landing descent speed, load swing) and, for a
vehicle log flown on simulated sensors, the estimate against the truth with its 1-sigma band, its errors
inside that band, and the innovations with theirs and the test ratios.

`plot_data` returns every array a figure draws, so a test can compare them with the decoded log; the
figures only draw what it returns. The vehicle side's internal channels (logs.topics: true state, power,
load) are used when present, the MAVLink telemetry otherwise; each series says its source.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from . import plan, topics
from .reader import LogReader

LANDING_LIMIT_CM_S = 1.0
LANDED_STATE_LANDING = 4
NOMINAL_CELL_V = 3.7

Series = dict[str, Any]  # name -> np.ndarray, plus "source" -> str

_MESSAGES = ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "SYS_STATUS", "BATTERY_STATUS",
             "EXTENDED_SYS_STATE", "HOME_POSITION")


def _col(msgs: list[tuple[int, dict]], key: str, scale: float = 1.0) -> np.ndarray:
    return np.array([np.nan if m[key] is None else m[key] * scale for _, m in msgs], dtype=float)


def _times(msgs: list[tuple[int, dict]], t0: int) -> np.ndarray:
    return np.array([(t - t0) * 1e-9 for t, _ in msgs], dtype=float)


def _capacity_j(r: LogReader, power: list[tuple[int, dict]]) -> tuple[float | None, str]:
    if power and power[-1][1].get("capacity_j"):
        return float(power[-1][1]["capacity_j"]), f"{topics.POWER}.capacity_j"
    if "battery_capacity_j" in r.metadata.get("vehicle", {}):
        return float(r.metadata["vehicle"]["battery_capacity_j"]), "vehicle.battery_capacity_j"
    p = r.metadata.get("parameters", {})
    if "BAT1_CAPACITY" in p and "BAT1_N_CELLS" in p:
        mah = float(p["BAT1_CAPACITY"].rpartition(":")[0])
        cells = float(p["BAT1_N_CELLS"].rpartition(":")[0])
        if mah > 0 and cells > 0:
            return mah * 3.6 * cells * NOMINAL_CELL_V, "BAT1_CAPACITY x BAT1_N_CELLS x 3.7 V"
    return None, ""


def _landing_window(t: np.ndarray, down: np.ndarray, ess: list[tuple[int, dict]], t0: int) -> tuple[float, float]:
    """The last landing: EXTENDED_SYS_STATE's LANDING run if reported, else the final descent (walking back
    from the end while the vehicle descends faster than 1 mm/s)."""
    if ess:
        states = [(tt, m["landed_state"]) for tt, m in ess]
        runs, start = [], None
        for i, (tt, s) in enumerate(states):
            if s == LANDED_STATE_LANDING and start is None:
                start = tt
            elif s != LANDED_STATE_LANDING and start is not None:
                runs.append((start, tt))
                start = None
        if start is not None:
            runs.append((start, states[-1][0]))
        if runs:
            a, b = runs[-1]
            return (a - t0) * 1e-9, (b - t0) * 1e-9
    moving = np.nonzero(down > 0.001)[0]
    if len(moving) == 0:
        return (t[-1], t[-1]) if len(t) else (0.0, 0.0)
    end = moving[-1]
    start = end
    while start > 0 and down[start - 1] > 0.001:
        start -= 1
    return float(t[start]), float(t[end])


def plot_data(r: LogReader) -> dict[str, Series]:
    """Every figure's arrays: {figure: {series: array, ..., "source": text}}; time in s from the log start."""
    t0 = r.start_ns
    names = {m: r.vehicle_topic(m) for m in _MESSAGES}
    internal = [t for t in (topics.TRUE_STATE, topics.POWER, topics.LOAD, topics.FAILURES, topics.ESTIMATE)
                if t in r.topics]
    got = r.json_topics([t for t in names.values() if t] + internal)
    msg = {m: got.get(t, []) if t else [] for m, t in names.items()}
    truth, power, load = (got.get(t, []) for t in (topics.TRUE_STATE, topics.POWER, topics.LOAD))
    out: dict[str, Series] = {}
    faults = got.get(topics.FAILURES, [])
    out["failures"] = {"t": _times(faults, t0), "label": [
        f"{v['unit']}{' ' + str(v['instance']) if v['instance'] else ''} {v['type']}" for _, v in faults],
        "source": topics.FAILURES}

    # position and attitude: the true state if the vehicle side logged it, else telemetry
    if truth:
        src = topics.TRUE_STATE
        tp = _times(truth, t0)
        n, e, d = _col(truth, "x"), _col(truth, "y"), _col(truth, "z")
        vn, ve, vd = _col(truth, "vx"), _col(truth, "vy"), _col(truth, "vz")
        ta, roll, pitch, yaw = tp, _col(truth, "roll"), _col(truth, "pitch"), _col(truth, "yaw")
        asrc = src
    else:
        lp = msg["LOCAL_POSITION_NED"]
        src = "LOCAL_POSITION_NED"
        tp = _times(lp, t0)
        n, e, d = _col(lp, "x"), _col(lp, "y"), _col(lp, "z")
        vn, ve, vd = _col(lp, "vx"), _col(lp, "vy"), _col(lp, "vz")
        att = msg["ATTITUDE"]
        ta, roll, pitch, yaw = _times(att, t0), _col(att, "roll"), _col(att, "pitch"), _col(att, "yaw")
        asrc = "ATTITUDE"
    gp = msg["GLOBAL_POSITION_INT"]
    if gp and not truth:
        out["altitude"] = {"t": _times(gp, t0), "alt_m": _col(gp, "relative_alt", 1e-3),
                           "source": "GLOBAL_POSITION_INT.relative_alt"}
    else:
        out["altitude"] = {"t": tp, "alt_m": -d, "source": f"{src}.z (up = -z)"}

    plans = [n for n in r.attachment_names if n.endswith(".plan")]
    plan_text = r.attachment(plans[0]) if plans else None
    home = None
    if msg["HOME_POSITION"]:
        h = msg["HOME_POSITION"][-1][1]
        home = (h["latitude"] * 1e-7, h["longitude"] * 1e-7)
    elif plan_text and plan.planned_home(plan_text.decode()):
        home = plan.planned_home(plan_text.decode())[:2]
    elif gp:
        home = (gp[0][1]["lat"] * 1e-7, gp[0][1]["lon"] * 1e-7)
    pn, pe = np.array([]), np.array([])
    if plan_text and home:
        pts = [plan.to_local(it.lat, it.lon, *home) for it in plan.plan_items(plan_text.decode()) if it.has_position]
        pn, pe = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
    out["track"] = {"north_m": n, "east_m": e, "plan_north_m": pn, "plan_east_m": pe, "source": src}
    out["trajectory3d"] = {"north_m": n, "east_m": e, "up_m": -d, "source": src}
    out["euler"] = {"t": ta, "roll_deg": np.degrees(roll), "pitch_deg": np.degrees(pitch),
                    "yaw_deg": np.degrees(yaw), "source": asrc}
    out["velocity"] = {"t": tp, "vn": vn, "ve": ve, "vd": vd, "ground_speed": np.hypot(vn, ve),
                       "speed": np.sqrt(vn ** 2 + ve ** 2 + vd ** 2), "source": src}

    # power and energy
    if power:
        tw, watts = _times(power, t0), _col(power, "power_w")
        used = _col(power, "energy_used_j")
        psrc, esrc = f"{topics.POWER}.power_w", f"{topics.POWER}.energy_used_j"
    else:
        ss = msg["SYS_STATUS"]
        tw = _times(ss, t0)
        watts = _col(ss, "voltage_battery", 1e-3) * _col(ss, "current_battery", 1e-2)
        psrc = "SYS_STATUS.voltage_battery x current_battery"
        bs = msg["BATTERY_STATUS"]
        if bs and all(m["energy_consumed"] >= 0 for _, m in bs):
            tw_e, used = _times(bs, t0), _col(bs, "energy_consumed", 100.0)
            esrc = "BATTERY_STATUS.energy_consumed"
        else:
            tw_e = tw
            used = np.concatenate([[0.0], np.cumsum(np.diff(tw) * 0.5 * (watts[1:] + watts[:-1]))]) \
                if len(tw) else np.array([])
            esrc = "integral of SYS_STATUS power"
    cap, csrc = _capacity_j(r, power)
    out["power"] = {"t": tw, "power_w": watts, "source": psrc}
    te = tw if power else tw_e
    out["energy"] = {"t": te, "used_j": used, "capacity_j": cap, "remaining_j": None if cap is None else cap - used,
                     "source": esrc, "capacity_source": csrc}

    # landing descent speed
    a, b = _landing_window(tp, vd, msg["EXTENDED_SYS_STATE"], t0)
    sel = (tp >= a) & (tp <= b)
    out["landing"] = {"t": tp[sel], "descent_cm_s": vd[sel] * 100.0, "limit_cm_s": LANDING_LIMIT_CM_S,
                      "window_s": (a, b), "source": f"{src}.vz"}

    est = got.get(topics.ESTIMATE, []) if topics.ESTIMATE in r.topics else []
    if est and truth:
        out.update(_estimate_data(r, est, truth, t0))
    if load:
        out["load"] = {"t": _times(load, t0), "swing_deg": _col(load, "swing_deg"),
                       "alpha_deg": np.degrees(_col(load, "alpha")), "beta_deg": np.degrees(_col(load, "beta")),
                       "source": topics.LOAD}
    return out


def _quat(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Body-to-NED quaternions (w, x, y, z) of 3-2-1 Euler angles, one row each."""
    cr, sr, cp, sp, cy, sy = (f(a / 2) for a in (roll, pitch, yaw) for f in (np.cos, np.sin))
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy], axis=1)


def attitude_error(est_rpy: tuple, true_rpy: tuple) -> np.ndarray:
    """The estimate's attitude error as a rotation vector in NED (rad, rows n, e, d): q_est = exp(err) q_true,
    the error the filter's sd_att_n/e/d are the 1-sigma of."""
    qe, qt = _quat(*est_rpy), _quat(*true_rpy)
    w1, v1 = qe[:, 0], qe[:, 1:]
    w2, v2 = qt[:, 0], -qt[:, 1:]  # (the true attitude's inverse)
    w = w1 * w2 - np.sum(v1 * v2, axis=1)
    v = w1[:, None] * v2 + w2[:, None] * v1 + np.cross(v1, v2)
    sign = np.where(w < 0, -1.0, 1.0)[:, None]
    n = np.linalg.norm(v, axis=1)
    angle = 2 * np.arctan2(n, np.abs(w))
    scale = np.where(n > 1e-15, angle / np.where(n > 1e-15, n, 1.0), 2.0)
    return v * sign * scale[:, None]


def _estimate_data(r: LogReader, est: list, truth: list, t0: int) -> dict[str, Series]:
    """The estimate against the truth at the same log times, its errors with the 1-sigma, and the innovations."""
    at = {t: m for t, m in truth}
    est = [(t, m) for t, m in est if t in at]
    tru = [(t, at[t]) for t, _ in est]
    t = _times(est, t0)
    out: dict[str, Series] = {}
    keys = ("x", "y", "z", "vx", "vy", "vz")
    e = {k: _col(est, k) for k in keys}
    g = {k: _col(tru, k) for k in keys}
    sd = {k: _col(est, "sd_" + k) for k in keys}
    rpy = tuple(_col(est, k) for k in ("roll", "pitch", "yaw"))
    trpy = tuple(_col(tru, k) for k in ("roll", "pitch", "yaw"))
    att = attitude_error(rpy, trpy) if len(t) else np.zeros((0, 3))
    gnss = r.json_messages(topics.sensor_topic("gnss")) if topics.sensor_topic("gnss") in r.topics else []
    out["estimate"] = {"t": t, **{f"est_{k}": e[k] for k in keys}, **{f"true_{k}": g[k] for k in keys},
                       **{f"sd_{k}": sd[k] for k in keys},
                       "gnss_t": _times(gnss, t0), "gnss_north": _col(gnss, "north"), "gnss_east": _col(gnss, "east"),
                       "gnss_down": _col(gnss, "down"),
                       "source": f"{topics.ESTIMATE} vs {topics.TRUE_STATE}; {topics.sensor_topic('gnss')}"}
    out["estimate_error"] = {"t": t, **{f"err_{k}": e[k] - g[k] for k in keys}, **{f"sd_{k}": sd[k] for k in keys},
                             "err_att_n_deg": np.degrees(att[:, 0]), "err_att_e_deg": np.degrees(att[:, 1]),
                             "err_att_d_deg": np.degrees(att[:, 2]),
                             **{f"sd_att_{a}_deg": np.degrees(_col(est, f"sd_att_{a}")) for a in "ned"},
                             "source": f"{topics.ESTIMATE} - {topics.TRUE_STATE}"}
    inn = r.json_messages(topics.INNOVATIONS) if topics.INNOVATIONS in r.topics else []
    kinds: dict[str, list] = {}
    for tt, m in inn:
        kinds.setdefault(m["kind"], []).append((tt, m))
    out["innovations"] = {"kinds": {k: {"t": _times(v, t0), "innovation": _col(v, "innovation"), "sd": _col(v, "sd"),
                                        "test_ratio": _col(v, "test_ratio")} for k, v in kinds.items()},
                          "source": topics.INNOVATIONS}
    return out


# ---- drawing -------------------------------------------------------------------------------
def _figure(title: str, rows: int = 1, projection: str | None = None) -> tuple[Any, Any]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 12, "axes.grid": True, "grid.alpha": 0.35, "lines.linewidth": 1.6})
    if projection:
        fig = plt.figure(figsize=(9, 7.5))
        ax = fig.add_subplot(111, projection=projection)
    else:
        fig, ax = plt.subplots(rows, 1, figsize=(10, 3.2 + 2.6 * rows), sharex=True, squeeze=False)
        ax = ax[:, 0]
    fig.suptitle(title, fontsize=15, fontweight="bold")
    return fig, ax


def _save(fig: Any, path: Path, source: str) -> Path:
    fig.text(0.99, 0.005, f"source: {source}", ha="right", va="bottom", fontsize=8, color="0.4")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


def _mark_failures(axs, marks: Series) -> None:
    """Injected faults as labelled vertical lines on a time-axis figure."""
    for i, (t, label) in enumerate(zip(marks["t"], marks["label"])):
        for ax in axs:
            ax.axvline(t, color="tab:red", ls=":", lw=1.2)
        axs[0].annotate(label, (t, 1.0), xycoords=("data", "axes fraction"), rotation=90, va="top", ha="right",
                        fontsize=8, color="tab:red")


def write_plots(path: str | Path, out_dir: str | Path) -> list[Path]:
    """Draw every figure the log has data for into out_dir; returns the PNG paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with LogReader(path) as r:
        data = plot_data(r)
        name = Path(path).name + (" (recovered)" if r.recovered else "")
    files = []

    d = data["altitude"]
    if len(d["t"]):
        fig, (ax,) = _figure(f"Altitude — {name}")
        ax.plot(d["t"], d["alt_m"], color="tab:blue")
        ax.set(xlabel="time [s]", ylabel="altitude above home [m]")
        _mark_failures([ax], data["failures"])
        files.append(_save(fig, out_dir / "altitude.png", d["source"]))

    d = data["track"]
    if len(d["north_m"]):
        fig, (ax,) = _figure(f"Horizontal track — {name}")
        ax.plot(d["east_m"], d["north_m"], color="tab:blue", label="flown")
        if len(d["plan_north_m"]):
            ax.plot(d["plan_east_m"], d["plan_north_m"], "o--", color="tab:orange", label="planned")
        ax.plot(d["east_m"][:1], d["north_m"][:1], "k^", ms=9, label="start")
        ax.set(xlabel="east [m]", ylabel="north [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="best")
        files.append(_save(fig, out_dir / "track_xy.png", d["source"]))

        d = data["trajectory3d"]
        fig, ax = _figure(f"3D trajectory — {name}", projection="3d")
        ax.plot(d["east_m"], d["north_m"], d["up_m"], color="tab:blue")
        ax.set(xlabel="east [m]", ylabel="north [m]", zlabel="up [m]")
        files.append(_save(fig, out_dir / "trajectory_3d.png", d["source"]))

    d = data["euler"]
    if len(d["t"]):
        fig, axs = _figure(f"Euler angles (3-2-1) — {name}", rows=3)
        for ax, key, label, c in zip(axs, ("roll_deg", "pitch_deg", "yaw_deg"), ("roll φ", "pitch θ", "yaw ψ"),
                                     ("tab:red", "tab:green", "tab:blue")):
            ax.plot(d["t"], d[key], color=c)
            ax.set_ylabel(f"{label} [deg]")
        axs[-1].set_xlabel("time [s]")
        _mark_failures(axs, data["failures"])
        files.append(_save(fig, out_dir / "euler.png", d["source"]))

    d = data["velocity"]
    if len(d["t"]):
        fig, (a1, a2) = _figure(f"Velocity and speed — {name}", rows=2)
        for key, label in (("vn", "north"), ("ve", "east"), ("vd", "down")):
            a1.plot(d["t"], d[key], label=label)
        a1.set_ylabel("velocity NED [m/s]")
        a1.legend(loc="upper right", ncol=3)
        a2.plot(d["t"], d["ground_speed"], label="ground speed", color="tab:purple")
        a2.plot(d["t"], d["speed"], "--", label="3D speed", color="0.3")
        a2.set(xlabel="time [s]", ylabel="speed [m/s]")
        a2.legend(loc="upper right")
        _mark_failures([a1, a2], data["failures"])
        files.append(_save(fig, out_dir / "velocity.png", d["source"]))

    d = data["power"]
    if len(d["t"]):
        fig, (ax,) = _figure(f"Battery power — {name}")
        ax.plot(d["t"], d["power_w"], color="tab:red")
        ax.set(xlabel="time [s]", ylabel="power [W]")
        files.append(_save(fig, out_dir / "power.png", d["source"]))

    d = data["energy"]
    if len(d["t"]):
        rows = 2 if d["capacity_j"] else 1
        fig, axs = _figure(f"Energy — {name}", rows=rows)
        axs[0].plot(d["t"], d["used_j"] / 1e3, color="tab:red", label="energy used")
        if d["capacity_j"]:
            axs[0].axhline(d["capacity_j"] / 1e3, color="k", ls="--", label=f"battery {d['capacity_j'] / 1e3:.1f} kJ")
            axs[0].set_ylim(0, d["capacity_j"] / 1e3 * 1.08)
            axs[1].plot(d["t"], d["remaining_j"] / 1e3, color="tab:green")
            axs[1].set_ylim(0, d["capacity_j"] / 1e3 * 1.08)
            axs[1].set_ylabel("remaining [kJ]")
        axs[0].set_ylabel("energy [kJ]")
        axs[0].legend(loc="center right")
        axs[-1].set_xlabel("time [s]")
        files.append(_save(fig, out_dir / "energy.png", f"{d['source']}; capacity: {d['capacity_source'] or '-'}"))

    d = data["landing"]
    if len(d["t"]):
        fig, (ax,) = _figure(f"Descent speed during landing — {name}")
        ax.plot(d["t"], d["descent_cm_s"], color="tab:blue", label="descent speed")
        ax.axhline(d["limit_cm_s"], color="tab:red", ls="--", label=f"limit {d['limit_cm_s']:g} cm/s")
        v = d["descent_cm_s"]
        last = float(np.nanmean(v[d["t"] >= d["t"][-1] - 2.0]))
        ax.set(xlabel="time [s]", ylabel="descent speed [cm/s]",
               title=f"max {np.nanmax(v):.2f} cm/s, last 2 s {last:.2f} cm/s")
        if np.nanmin(v) > 0 and np.nanmax(v) > 20 * np.nanmin(v):
            ax.set_yscale("log")  # fast descent and the final cm/s both readable
        ax.legend(loc="best")
        files.append(_save(fig, out_dir / "landing_descent.png", d["source"]))

    if "estimate" in data:
        files += _draw_estimate(data, name, out_dir)
    if "load" in data:
        d = data["load"]
        fig, (a1, a2) = _figure(f"Slung load swing — {name}", rows=2)
        a1.plot(d["t"], d["swing_deg"], color="tab:purple")
        a1.set_ylabel("swing from vertical [deg]")
        a2.plot(d["t"], d["alpha_deg"], label="α")
        a2.plot(d["t"], d["beta_deg"], label="β")
        a2.set(xlabel="time [s]", ylabel="cable angles [deg]")
        a2.legend(loc="best")
        files.append(_save(fig, out_dir / "load_swing.png", d["source"]))
    return files


INNOVATION_ROWS = (("GNSS velocity", ("gps_vel0", "gps_vel1", "gps_vel2"), "m/s"),
                   ("GNSS position", ("gps_pos0", "gps_pos1", "gps_pos2"), "m"),
                   ("height", ("baro", "range"), "m"), ("heading", ("heading",), "rad"))
AXIS_NAME = {"n": "north", "e": "east", "d": "down"}
AXIS_LABEL = {"gps_vel0": "north", "gps_vel1": "east", "gps_vel2": "down", "gps_pos0": "north", "gps_pos1": "east",
              "gps_pos2": "down", "baro": "barometer", "range": "range finder", "heading": "compass"}


def _band(ax, t, centre, sd, color, label) -> None:
    ax.fill_between(t, centre - sd, centre + sd, color=color, alpha=0.22, lw=0, label=label)


def _draw_estimate(data: dict[str, Series], name: str, out_dir: Path) -> list[Path]:
    """Estimate vs truth with the 1-sigma band, the errors inside theirs, the innovations and test ratios."""
    files = []
    d = data["estimate"]
    fig, axs = _figure(f"Estimate vs truth — {name}", rows=3)
    for ax, k, sign, label, gk in zip(axs, ("x", "y", "z"), (1, 1, -1), ("north", "east", "up"),
                                      ("gnss_north", "gnss_east", "gnss_down")):
        if len(d["gnss_t"]):
            ax.plot(d["gnss_t"], sign * d[gk], ".", ms=2, color="0.6", label="GNSS fix")
        _band(ax, d["t"], sign * d[f"est_{k}"], d[f"sd_{k}"], "tab:blue", "estimate ± 1σ")
        ax.plot(d["t"], sign * d[f"est_{k}"], color="tab:blue", lw=1.2, label="estimate")
        ax.plot(d["t"], sign * d[f"true_{k}"], color="k", lw=1.0, ls="--", label="truth")
        ax.set_ylabel(f"{label} [m]")
    axs[0].legend(loc="upper right", ncol=4, fontsize=9)
    axs[-1].set_xlabel("time [s]")
    _mark_failures(axs, data["failures"])
    files.append(_save(fig, out_dir / "estimate_vs_truth.png", d["source"]))

    d = data["estimate_error"]
    fig, axs = _figure(f"Estimation error and its 1-sigma — {name}", rows=4)
    colors = dict(zip("ned", ("tab:blue", "tab:green", "tab:red")))
    rows = ((("x", "n"), ("y", "e")), (("z", "d"),), (("vx", "n"), ("vy", "e"), ("vz", "d")))
    for ax, row, label in zip(axs, rows, ("horizontal position error [m]", "height error (down) [m]",
                                          "velocity error [m/s]")):
        for k, a in row:
            _band(ax, d["t"], 0.0 * d[f"sd_{k}"], d[f"sd_{k}"], colors[a], None)
        for k, a in row:
            ax.plot(d["t"], d[f"err_{k}"], color=colors[a], lw=1.0, label=AXIS_NAME[a])
        ax.set_ylabel(label)
        ax.legend(loc="upper right", ncol=3, fontsize=9)
    for a in "ned":
        _band(axs[3], d["t"], 0.0 * d[f"sd_att_{a}_deg"], d[f"sd_att_{a}_deg"], colors[a], None)
    for a in "ned":
        axs[3].plot(d["t"], d[f"err_att_{a}_deg"], color=colors[a], lw=1.0, label=f"about {AXIS_NAME[a]}")
    axs[3].set(xlabel="time [s]", ylabel="attitude error [deg]")
    axs[3].legend(loc="upper right", ncol=3, fontsize=9)
    _mark_failures(axs, data["failures"])
    files.append(_save(fig, out_dir / "estimate_error.png", d["source"] + "; shaded: the estimate's ±1σ"))

    kinds = data["innovations"]["kinds"]
    rows = [row for row in INNOVATION_ROWS if any(k in kinds for k in row[1])]
    if rows:
        fig, axs = _figure(f"Innovations and ±1σ — {name}", rows=len(rows) + 1)
        for ax, (title, names, unit) in zip(axs, rows):
            for k, c in zip(names, ("tab:blue", "tab:green", "tab:red")):
                if k in kinds:
                    v = kinds[k]
                    ax.plot(v["t"], v["innovation"], ".", ms=2, color=c, label=AXIS_LABEL[k])
                    ax.plot(v["t"], v["sd"], color=c, lw=0.8, alpha=0.7)
                    ax.plot(v["t"], -v["sd"], color=c, lw=0.8, alpha=0.7)
            ax.set_ylabel(f"{title} [{unit}]")
            ax.legend(loc="upper right", ncol=3, fontsize=9)
            shown = [np.abs(kinds[k][f]) for k in names if k in kinds for f in ("innovation", "sd")]
            top = np.nanpercentile(np.concatenate(shown), 99.5) if shown else 0.0
            if top > 0:  # (the first fusions after alignment, with metres of sigma, would flatten the rest)
                ax.set_ylim(-1.3 * top, 1.3 * top)
        ax = axs[-1]
        for k, v in kinds.items():
            ax.plot(v["t"], v["test_ratio"], ".", ms=2, label=k)
        ax.axhline(1.0, color="tab:red", ls="--", lw=1.0, label="gate")
        ax.set(xlabel="time [s]", ylabel="test ratio")
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_ylim(bottom=0.0)
        ax.legend(loc="upper right", ncol=5, fontsize=8)
        _mark_failures(axs, data["failures"])
        files.append(_save(fig, out_dir / "innovations.png", data["innovations"]["source"]))
    return files


def nan_equal(a: np.ndarray, b: np.ndarray) -> bool:
    """Arrays equal, NaN equal to NaN (for the tests comparing plot data with the log)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))

