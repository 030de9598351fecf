"""The vehicle side of sensing: the simulated sensors, the EKF, and what the autopilot reads from them.

`Flight.est()` asks `Sensing.update(x, tick)` once per control tick: at the IMU rate (the
rate loop's) it samples every sensor from the true state and runs the filter. The autopilot
then builds its estimate from the filter's output; the true state stays with the flight for
the trace, the logs and the reports. Parameters are re-read whenever one changes.
"""

from __future__ import annotations

import math

import numpy as np

from sim.frames import euler_from_quat
from sim.layout import S_POS, S_QUAT, S_RATE, S_TIME, S_VEL
from sim.sensors import SensorConfig, Sensors
from sim.sensors.layout import B_ALT, B_PRESS, B_TEMP, I_ACC, I_GYRO, I_T, M_FIELD, N_BARO, N_IMU, N_MAG, N_RNG
from sim.sensors.suite import SC_GNSS
from sim.sensors.layout import (
    G_ALT, G_EPH, G_EPV, G_FIX, G_HDOP, G_LAT, G_LON, G_SACC, G_SATS, G_TARR, G_VDOP, G_VEL,
)

from .core import (
    ARENA_F, ARENA_I, CORRECTED, E_BG, E_P, E_TH, E_V, GA_DELAY, GA_DUE, GA_REST, GA_ROW, GA_T, H_RNG_D, H_RNG_T, MEAS_GNSS, N_GA, X_BA, X_BG, X_P,
    X_Q, X_V, adopt, rot,
)
from .ekf import GPS_FAIL_TEXT, Ekf
from .params import EkfParams
from .replay import feed


_SENSOR_TAPS = frozenset(("imu", "poll"))  # methods a test may replace on the instance (compiled_ok)
_EKF_TAPS = frozenset(("imu", "baro", "mag", "rng", "gnss"))


class Sensing:
    def __init__(self, cfg: SensorConfig, home, params, seed: int, gravity: float, imu_hz: float, physics_hz: float):
        self.cfg = cfg
        self.sensors = Sensors(cfg, home, seed=seed, gravity=gravity)
        self.ekf = Ekf(EkfParams.from_registry(params), home, gravity)
        self.params = params
        params.subscribe(lambda name, value: self._reread(name))
        self.imu_hz = imu_hz
        self.physics_hz = physics_hz
        self.count = 0
        self.next_tick = 0
        self.x_prev: np.ndarray | None = None
        self.fixes: list[np.ndarray] = []  # GNSS fixes delivered since the last update
        self._last_imu: np.ndarray | None = None  # (last_imu, last_baro, last_mag)
        self._last_baro: np.ndarray | None = None
        self._last_mag: np.ndarray | None = None
        self._fresh = 0  # samples the compiled ticks left in _sample, _baro, _mag, _rng, not yet copied (bits 1-8)
        self._sent = {"mag": None, "baro": None}  # samples already reported in HIGHRES_IMU
        self.last_fix: np.ndarray | None = None
        self._streams = tuple(self.sensors.streams[k] for k in ("imu", "baro", "mag", "rng"))
        self._imu = np.zeros(5, np.int64)  # the compiled path's IMU schedule and counters (compiled_args)
        self._ni = np.zeros(4, np.int64)  # deviates used of the imu, baro, mag and rng blocks
        self._baro, self._mag, self._rng = np.zeros(N_BARO), np.zeros(N_MAG), np.zeros(N_RNG)
        self._got = np.zeros(3, np.int64)
        self._sample = np.zeros(N_IMU)
        self._gyro = np.zeros(3)
        self._rec = np.zeros((4, 5))  # the last fusion of each kind there (imu_predict)
        self._gz = np.zeros(6)  # the GNSS fix fused there
        self._ga = np.full(N_GA, math.nan)  # the next fix, for the compiled tick it arrives at to queue (core.GA_*)
        self._ga_fix: np.ndarray | None = None  # the fix _ga holds the row of, and its (north, east, up)
        self._ga_neu: tuple = ()
        self._args: list | None = None  # compiled_args' list
        self._arrival: tuple = ()  # what _prepare_arrival last decided, and on what (its memo)
        self._taps = (vars(self.sensors).keys(), vars(self.ekf).keys())  # (live views: compiled_ok's test)
        owners = {"sensors": self.sensors, "ekf": self.ekf, "sensing": self}
        self._fa = adopt(owners, ARENA_F, np.float64)  # those arrays, as views of two (run_between_sensing)
        self._ia = adopt(owners, ARENA_I, np.int64)

    def _reread(self, name: str) -> None:
        if name.startswith(("EKF2_", "VFC_EKF_")):
            self.ekf.set_params(EkfParams.from_registry(self.params))

    def update(self, x: np.ndarray, tick: int, landed: bool) -> None:
        """Sample the sensors and step the filter if an IMU sample is due at this tick."""
        if tick < self.next_tick:
            return
        self.count += 1
        self.next_tick = math.ceil(self.count * self.physics_hz / self.imu_hz - 1e-9)
        if self.x_prev is None or x[S_TIME] <= self.x_prev[S_TIME]:
            self.x_prev = x.copy()
            return
        self.ekf.landed = landed
        self.fixes.clear()
        if self._fresh:  # (the fault table's last good values first)
            self._copy_fresh()
        imu, got = feed(self.ekf, self.sensors, self.x_prev, x, self.fixes)
        if imu is not None:
            self._last_imu = imu
        if got.baro is not None:
            self._last_baro = got.baro
        if got.mag is not None:
            self._last_mag = got.mag
        if self.fixes:
            self.last_fix = self.fixes[-1]
        self.x_prev = x.copy()

    # ---- the compiled path: IMU ticks between Python ticks (vfc.control.inner.run_between_sensing) ----
    def compiled_ok(self, rate_next_tick: int) -> bool:
        """Whether IMU ticks may run compiled: the filter aligned, no sensor fault set, the IMU on the rate
        loop's schedule, the sensors' and the filter's own methods (every other case takes the Python
        path, tick by tick)."""
        return (self.ekf.status.tilt_aligned and not self.sensors.faults.faults and self.x_prev is not None
                and self.next_tick == rate_next_tick
                # and nobody has tapped the sensors or the filter (a test recording every sample)
                and self._taps[0].isdisjoint(_SENSOR_TAPS) and self._taps[1].isdisjoint(_EKF_TAPS))

    def compiled_args(self) -> list:
        """The arrays and figures run_between_sensing reads and updates in place, from `fa` on (one list, reused)."""
        sn, e = self.sensors, self.ekf
        st, sb, sm, sr = self._streams
        self._imu[0], self._imu[1], self._imu[3] = self.count, self.next_tick, e.status.at_rest
        ni = self._ni
        ni[0], ni[1], ni[2], ni[3] = st.i, sb.i, sm.i, sr.i
        if e.gyro is not self._gyro:  # (compiled_done leaves the compiled ticks' own array there)
            self._gyro[:] = e.gyro
        e.gnss_velocity_for_resets()
        e.samples_live()
        fusing = e.status.gnss_fusing
        a = self._args
        if a is None:  # what stays the same (the rest is filled in below, every time)
            cfg = sn.cfg
            a = self._args = [
                self._fa, self._ia, self.imu_hz, None, sn.g, None, None, cfg.mag.rate_hz,
                cfg.rng.rate_hz if cfg.rng.enabled else 0.0, None, None, None, None, None, None, None, e.g, None, None]
        a[3] = self.x_prev
        a[5] = st.buf if st.i + 12 * 16 <= st.BLOCK else st.two_blocks()  # (a stretch: up to ~9 IMU ticks)
        a[6] = self._prepare_arrival()
        a[9], a[10], a[11] = sb.buf, sm.buf, sr.buf
        a[12], a[13], a[14] = e.baro_ref, e.horizon, e.queue
        a[15] = e.innovation_log is None  # can_fuse (the log is kept in Python)
        a[17], a[18] = e._gnss_t, fusing
        return a

    def _prepare_arrival(self) -> float:
        """The next queued fix for the compiled tick it arrives at to queue (`_ga`, core.GA_*), if the filter would
        take it whatever its checks say now (they have passed, and stay so; a 3D fix) and the one after arrives
        well later; returns the arrival the compiled ticks must stop at instead (python_part), inf if none."""
        q, ga, e = self.sensors.gnss_queue, self._ga, self.ekf
        if not q:
            ga[GA_DUE] = math.inf
            return math.inf
        fix = q[0]
        nxt = q[1] if len(q) > 1 else None
        checks, prm = e.status.gps_checks_passed, e.prm
        m = self._arrival  # (the same fixes, checks and parameters: the same answer)
        if m and m[0] is fix and m[1] is nxt and m[2] is checks and m[3] is prm:
            ga[GA_DUE] = m[4]
            return m[5]
        t_next = nxt[G_TARR] if nxt is not None else math.inf
        if not (checks and fix[G_FIX] >= 3 and t_next > fix[G_TARR] + 0.01):
            ga[GA_DUE] = math.inf
            self._arrival = (fix, nxt, checks, prm, math.inf, fix[G_TARR])
            return fix[G_TARR]
        if self._ga_fix is not fix:
            self._ga_fix, self._ga_neu = fix, e.gnss_neu(fix)
            ga[GA_ROW:GA_ROW + 6] = e.gnss_row(fix, self._ga_neu)
        ga[GA_DUE], ga[GA_DELAY] = fix[G_TARR], e.prm.EKF2_GPS_DELAY * 1e-3
        self._arrival = (fix, nxt, checks, prm, fix[G_TARR], t_next)
        return t_next

    def python_part(self, x: np.ndarray) -> bool:
        """After run_between_sensing and compiled_done: if it stopped for a GNSS fix, arriving at an IMU tick (hand
        it to the filter, as feed() does before that tick's IMU sample) or reached by the fusion horizon within one
        (its fusion and the rest of that IMU step: Ekf.resume), do that and return True: the caller then flies
        on from that tick."""
        code = int(self._imu[4])
        if not code:
            return False
        self._imu[4] = 0
        if code == 1:
            t = float(x[S_TIME])
            for fix in self.sensors.arrivals(t) or ():
                self.ekf.gnss(fix, t)
                self.last_fix = fix
        else:
            self.ekf.resume(bool(code & CORRECTED))
        return True

    def compiled_done(self) -> None:
        """Bring the Python side up to date after run_between_sensing flew IMU ticks (what `update` keeps; the
        newest samples are copied out when read: _copy_fresh)."""
        sn, e = self.sensors, self.ekf
        status = e.status
        ga = self._ga
        if ga[GA_T] == ga[GA_T]:  # the prepared fix arrived and was queued there: its checks (Ekf.gnss_queued)
            ta = float(ga[GA_T])
            ga[GA_T] = math.nan
            status.at_rest = bool(ga[GA_REST])  # (as the checks saw it at that tick)
            for fix in sn.arrivals(ta) or ():  # (the prepared one: the next arrives later)
                e.gnss_queued(fix, ta, self._ga_neu)
                self.last_fix = fix
        count, next_tick, n, at_rest, _ = self._imu.tolist()
        if n == 0:
            return
        self.count, self.next_tick = count, next_tick
        xp = self.x_prev
        t_last = float(xp[S_TIME])
        if t_last + 1e-9 >= sn.sched[SC_GNSS]:  # (due only when the last IMU tick was `end`'s: sample_gnss's test)
            sn.sample_gnss(xp, t_last)
        st, sb, sm, sr = self._streams
        i, sb.i, sm.i, sr.i = self._ni.tolist()  # (only the IMU's may run on into its next block: two_blocks)
        if i > st.BLOCK:
            st.next_block()
            i -= st.BLOCK
        st.i = i
        b, m, r = self._got.tolist()
        self._fresh |= 1 | (2 if b else 0) | (4 if m else 0) | (8 if r else 0)
        e.t = float(self._sample[I_T])
        status.at_rest = bool(at_rest)
        e.gyro = self._gyro  # (the Python tick replaces it, never writes into it; compiled_args then copies back)
        rec = self._rec.tolist()
        e.record_fusions(rec)
        g = rec[MEAS_GNSS]
        if g[4]:  # a GNSS fix fused there (core.fuse_gnss_queued)
            e.t_delayed = g[0]
            e.gnss_fused(tuple(self._gz.tolist()), e._gnss_res.tolist(), g[1] != 0.0)
        e.t_delayed = e._acc[4]
        h = e._sync_health()
        rt = h[H_RNG_T]
        if rt > -math.inf and (status.last_range is None or status.last_range[0] != rt):
            status.last_range = (rt, h[H_RNG_D])
        self.fixes.clear()

    def _copy_fresh(self) -> None:
        """Copy out the newest samples the compiled ticks left (compiled_done marks them): last_imu, last_baro,
        last_mag and the fault table's last good values (what `update` keeps of a Python tick's samples)."""
        fresh, self._fresh = self._fresh, 0
        last = self.sensors.faults.last
        if fresh & 1:
            self._last_imu = last["imu"] = last["gyro"] = last["accel"] = self._sample.copy()
        if fresh & 2:
            self._last_baro = last["baro"] = self._baro.copy()
        if fresh & 4:
            self._last_mag = last["mag"] = self._mag.copy()
        if fresh & 8:
            last["rng"] = self._rng.copy()

    @property
    def last_imu(self) -> np.ndarray | None:
        if self._fresh:
            self._copy_fresh()
        return self._last_imu

    @property
    def last_baro(self) -> np.ndarray | None:
        if self._fresh:
            self._copy_fresh()
        return self._last_baro

    @property
    def last_mag(self) -> np.ndarray | None:
        if self._fresh:
            self._copy_fresh()
        return self._last_mag

    @property
    def last_mag_time(self) -> float | None:
        """The newest compass sample's time (what the failure detectors watch at 20 Hz), without copying
        the compiled ticks' newest samples out as last_mag does."""
        if self._fresh & 4:
            return float(self._mag[0])
        return None if self._last_mag is None else float(self._last_mag[0])

    # ---- what the autopilot reads ------------------------------------------------------
    def state(self) -> tuple[tuple, tuple, tuple, tuple]:
        """(position NED, velocity NED, quaternion, bias-corrected body rates) of the output predictor."""
        e = self.ekf
        o, w = e.out.tolist(), e.gyro.tolist()  # (floats: the same values, cheaper than numpy scalars)
        return ((o[X_P], o[X_P + 1], o[X_P + 2]), (o[X_V], o[X_V + 1], o[X_V + 2]),
                (o[X_Q], o[X_Q + 1], o[X_Q + 2], o[X_Q + 3]), (w[0], w[1], w[2]))

    def estimated_state(self, x: np.ndarray) -> np.ndarray:
        """A copy of the plant state with position, velocity, attitude and rates replaced by the estimate
        (what telemetry reports on sensors: ATTITUDE, GLOBAL_POSITION_INT, VFR_HUD, ... from the EKF)."""
        y = x.copy()
        e = self.ekf
        y[S_POS:S_POS + 3] = e.pos
        y[S_VEL:S_VEL + 3] = e.vel
        y[S_QUAT:S_QUAT + 4] = e.q
        y[S_RATE:S_RATE + 3] = e.gyro
        return y

    def trace_row(self) -> tuple:
        """What the trace's EST_COLUMNS need of this tick, raw: the output state and, once aligned, the
        covariance's diagonal (as floats); `est_columns` derives the columns when the trace is read."""
        e = self.ekf
        return e.out.tolist(), (e.P.diagonal().tolist() if e.status.tilt_aligned else None)

    def preflight_failure(self) -> str:
        """PX4's pre-flight message for the first estimator or GNSS check that fails, or ''."""
        st = self.ekf.status
        if not st.tilt_aligned:
            return "Preflight Fail: ekf2 missing data"
        if not st.yaw_aligned:
            return "Preflight Fail: no heading reference"
        flags = st.gps_fail_flags
        if flags:
            bit = (flags & -flags).bit_length() - 1
            return f"Preflight Fail: {GPS_FAIL_TEXT[bit]}"
        if not self.ekf.local_position_valid:
            return "Preflight Fail: Estimator not using GPS"
        return ""

    def gps_raw_int(self) -> tuple:
        """GPS_RAW_INT fields from the receiver's last fix, as PX4 fills them: eph/epv are HDOP/VDOP x 100,
        the metric accuracies go in h_acc/v_acc (mm) and vel_acc (mm/s); no fix yet: fix type 0."""
        f = self.last_fix
        t_us = int(round(self.x_prev[S_TIME] * 1e6)) if self.x_prev is not None else 0
        if f is None:
            return (t_us, 0, 0, 0, 0, 0xFFFF, 0xFFFF, 0xFFFF, 0xFFFF, 0, 0, 0, 0, 0, 0, 0)
        gs = math.hypot(f[G_VEL], f[G_VEL + 1])
        cog = int(round(math.degrees(math.atan2(f[G_VEL + 1], f[G_VEL])) % 360 * 100)) % 36000 if gs > 0.1 else 0xFFFF
        alt_mm = int(round(f[G_ALT] * 1000))
        return (t_us, int(f[G_FIX]), int(round(f[G_LAT] * 1e7)), int(round(f[G_LON] * 1e7)), alt_mm,
                min(int(round(f[G_HDOP] * 100)), 0xFFFE), min(int(round(f[G_VDOP] * 100)), 0xFFFE),
                min(int(gs * 100), 0xFFFE), cog, int(f[G_SATS]), alt_mm, int(round(f[G_EPH] * 1000)),
                int(round(f[G_EPV] * 1000)), int(round(f[G_SACC] * 1000)), 0, 0)

    def highres_imu(self) -> tuple | None:
        """HIGHRES_IMU fields as PX4 fills them: accel and gyro minus the EKF's biases, the compass in gauss,
        abs_pressure in Pa (PX4's choice; common.xml says hPa), fields_updated bits 0-5 always, 6-8 for a new
        compass sample, 9, 11, 12 for a new baro sample since the last message."""
        imu, baro, mag = self.last_imu, self.last_baro, self.last_mag
        if imu is None or baro is None or mag is None:
            return None
        ba = self.ekf.X[X_BA:X_BA + 3]
        bits = 0x3F
        if self._sent["mag"] is not mag:
            bits |= 0x1C0
        if self._sent["baro"] is not baro:
            bits |= (1 << 9) | (1 << 11) | (1 << 12)
        self._sent["mag"], self._sent["baro"] = mag, baro
        acc = imu[I_ACC:I_ACC + 3] - ba
        gyr = imu[I_GYRO:I_GYRO + 3] - self.gyro_bias
        return (int(round(imu[I_T] * 1e6)), acc[0], acc[1], acc[2], gyr[0], gyr[1], gyr[2],
                mag[M_FIELD], mag[M_FIELD + 1], mag[M_FIELD + 2], baro[B_PRESS], 0.0, baro[B_ALT], baro[B_TEMP],
                bits, 0)

    def scaled_imu(self, boot_ms: int) -> tuple | None:
        """SCALED_IMU fields as PX4 fills them from sensor instance 0: the sensor's own reading (no EKF bias
        removed) in mG, mrad/s and mgauss (int16), the baro's temperature in cdegC."""
        imu, mag, baro = self.last_imu, self.last_mag, self.last_baro
        if imu is None or mag is None:
            return None

        def i16(v: float) -> int:
            return max(-32767, min(32767, int(round(v))))

        acc = [i16(a * 1000.0 / 9.80665) for a in imu[I_ACC:I_ACC + 3]]
        gyr = [i16(w * 1000.0) for w in imu[I_GYRO:I_GYRO + 3]]
        m = [i16(b * 1000.0) for b in mag[M_FIELD:M_FIELD + 3]]
        temp = i16(baro[B_TEMP] * 100) if baro is not None else 0
        return (boot_ms, *acc, *gyr, *m, temp or 1)

    def odometry(self) -> tuple:
        """ODOMETRY fields as PX4's stream sends vehicle_odometry: LOCAL_NED pose, BODY_FRD velocity and rates,
        the diagonal variances at PX4's indices of the upper-triangle covariances (NaN elsewhere),
        estimator type AUTOPILOT."""
        e = self.ekf
        q = e.q
        r = rot(q)
        v_body = r.T @ e.vel
        nan = math.nan
        pose, vel = [nan] * 21, [nan] * 21
        if e.status.tilt_aligned:
            d = np.diag(e.P)
            pv = r.T @ e.P[E_V:E_V + 3, E_V:E_V + 3] @ r
            for k, (i, j) in enumerate(((0, 0), (6, 1), (11, 2))):
                pose[i] = d[E_P + j]
                pose[(15, 18, 20)[k]] = d[E_TH + j]
                vel[i] = pv[j, j]
                vel[(15, 18, 20)[k]] = self.gyro_variance[j]
        t_us = int(round(self.x_prev[S_TIME] * 1e6)) if self.x_prev is not None else 0
        p = e.pos
        return (t_us, 1, 12, p[0], p[1], p[2], [float(c) for c in q], float(v_body[0]), float(v_body[1]),
                float(v_body[2]), float(e.gyro[0]), float(e.gyro[1]), float(e.gyro[2]), pose, vel,
                0, 8, 100 if e.local_position_valid else 0)  # reset_counter: no state resets yet

    @property
    def gyro_variance(self) -> np.ndarray:
        """Variance of the bias-corrected rates: the gyro bias's plus the white noise at the filter rate."""
        d = np.diag(self.ekf.P)[E_BG:E_BG + 3]
        return d + self.ekf.prm.EKF2_GYR_NOISE ** 2

    def scaled_pressure(self) -> tuple | None:
        """SCALED_PRESSURE fields: press_abs hPa, temperature cdegC (PX4's sensor_baro instance 0)."""
        b = self.last_baro
        if b is None:
            return None
        return (int(b[0] * 1000) & 0xFFFFFFFF, b[B_PRESS] * 0.01, 0.0, int(round(b[B_TEMP] * 100)), 0)

    # MAV_SYS_STATUS_SENSOR bits (common.xml) that depend on the estimator, and ESTIMATOR_STATUS_FLAGS
    GPS, AHRS, ATTITUDE, XY_POS = 0x20, 0x200000, 0x800, 0x4000

    def sys_status_bits(self, present: int, health: int) -> tuple[int, int, int]:
        """(present, enabled, health) as PX4's health report sets them: the GPS bit is present only while
        the EKF fuses GNSS; the attitude estimate is healthy once aligned; position control once the local
        position is valid. Enabled is present or unhealthy ("required but missing")."""
        st = self.ekf.status
        unhealthy = 0
        if not st.gnss_fusing:
            present &= ~self.GPS
            unhealthy |= self.GPS
        if not (st.tilt_aligned and st.yaw_aligned):
            unhealthy |= self.AHRS | self.ATTITUDE
        if not self.ekf.local_position_valid:
            unhealthy |= self.XY_POS
        health &= ~unhealthy
        return present, present | unhealthy, health

    def estimator_status(self) -> tuple:
        """ESTIMATOR_STATUS fields (time_usec, flags, vel, pos_horiz, pos_vert, mag, hagl, tas ratios,
        pos_horiz_accuracy, pos_vert_accuracy), with the flags EKF2's get_ekf_soln_status sets."""
        e, st = self.ekf, self.ekf.status
        aligned = st.tilt_aligned and st.yaw_aligned
        local = e.local_position_valid
        rng = st.innovations.get("range")
        agl = rng is not None and e.t_delayed - rng[0] < 1.0
        glitch = st.gps_glitch
        flags = ((1 if aligned else 0) | (2 if local else 0) | (4 if aligned else 0) | (8 if local else 0)
                 | (16 if local else 0) | (32 if aligned else 0) | (64 if agl else 0) | (128 if st.at_rest else 0)
                 | (256 if st.gnss_fusing else 0) | (512 if st.gnss_fusing else 0) | (1024 if glitch else 0)
                 | (2048 if st.bad_acc_vertical or st.bad_acc_clipping else 0))
        sd = e.sigmas() if st.tilt_aligned else {"pos_h": 0.0, "pos_v": 0.0}
        t_us = int(round(self.x_prev[S_TIME] * 1e6)) if self.x_prev is not None else 0
        return (t_us, flags, st.vel_test_ratio, st.pos_test_ratio, st.hgt_test_ratio, st.hdg_test_ratio,
                st.rng_test_ratio if agl else 0.0, 0.0, sd["pos_h"], sd["pos_v"])

    @property
    def gyro_bias(self) -> np.ndarray:
        return self.ekf.X[X_BG:X_BG + 3]


def est_columns(raw: tuple) -> tuple:
    """The estimate and its 1-sigma for the trace's EST_COLUMNS (vfc.flight) from a `Sensing.trace_row`."""
    o, d = raw
    p, v, q = o[X_P:X_P + 3], o[X_V:X_V + 3], o[X_Q:X_Q + 4]
    roll, pitch, yaw = euler_from_quat(q)
    if d is not None:  # (Ekf.sigmas' figures, without its dict)
        sd = (math.sqrt(d[E_P] + d[E_P + 1]), math.sqrt(d[E_P + 2]), math.sqrt(d[E_V] + d[E_V + 1]),
              math.sqrt(d[E_TH] + d[E_TH + 1] + d[E_TH + 2]))
    else:
        sd = (math.nan, math.nan, math.nan, math.nan)
    return (p[0], p[1], p[2], v[0], v[1], v[2], roll, pitch, yaw, *sd)


SENSOR_NAMES = ("ideal", "rtk", "default")  # VFC_SENSORS values 0, 1, 2


def choose_profile(name: str | None, params, user_set=()) -> SensorConfig:
    """The run's sensor profile: `--sensors NAME` if given (written to VFC_SENSORS), else VFC_SENSORS.

    The profile's filter tuning (PROFILE_TUNING) is applied to every EKF parameter the user did
    not set. Raises sim.sensors.SensorProfileError (one line) for an unknown name.
    """
    from sim.sensors import SensorProfileError, profile

    from .params import PROFILE_TUNING

    if name is None:
        name = SENSOR_NAMES[int(params.get("VFC_SENSORS"))]
    elif name not in SENSOR_NAMES:
        raise SensorProfileError(f"unknown sensor profile {name!r} (choose from {', '.join(SENSOR_NAMES)})")
    params.set("VFC_SENSORS", SENSOR_NAMES.index(name))
    for pname, value in PROFILE_TUNING.get(name, {}).items():
        if pname not in user_set:
            params.set(pname, value)
    return profile(name)


def add_sensor_option(p, default: str | None = None, why: str = "") -> None:
    """The --sensors option of `vfc fly`, `vfc run` and `vfc demo`: None leaves the choice to VFC_SENSORS
    (2 = default unless a parameter file says otherwise); `vfc demo` gives its own default and the reason."""
    told = f"default: {default}{why}" if default else "default: parameter VFC_SENSORS, 2 = default"
    p.add_argument("--sensors", choices=SENSOR_NAMES, default=default, metavar="NAME",
                   help="sensor profile: ideal (perfect sensing, no estimator), rtk (RTK GNSS + range finder) "
                        f"or default (u-blox GNSS, MEMS IMU, baro, compass) through the EKF ({told})")
