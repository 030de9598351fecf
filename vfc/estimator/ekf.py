"""The estimator: alignment, GNSS checks, a delayed fusion horizon and an output predictor around core.py.

Measurements wait in a time-ordered queue and are fused when the filter's state (kept
EKF2_GPS_DELAY + 5 ms behind the newest IMU sample) reaches their time of validity, so a
GNSS fix is fused against the state at the instant it was measured. The output the
autopilot reads is that state run forward through the buffered IMU samples (recomputed after
every correction, stepped incrementally otherwise), as EKF2's output predictor does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ground.missionfile import global_to_local
from sim.sensors.layout import (
    B_ALT, G_EPH, G_EPV, G_FIX, G_HDOP, G_LAT, G_LON, G_ALT, G_SACC, G_SATS, G_VDOP, G_VEL, I_ACC, I_CLIP, I_DT,
    I_GYRO, I_T, M_FIELD, R_DIST, R_VALID,
)

from .core import (
    ALL_STATES, BUF_CAP, BADACC_BIAS_PNOISE, E_BA, E_BB, E_BG, E_BN, E_P, E_TH, E_V, F_BARO_GATE, F_BARO_R, F_DECL,
    F_GPS_P_GATE, F_GPS_P_NOISE, F_GPS_V_GATE, F_GPS_V_NOISE, F_GPS_VZ_R, F_HDG_GATE, F_MAG_R, F_MIN_RNG, F_RESET_RP, F_RESET_RV, F_RESET_RVD, F_RNG_GATE, F_RNG_HMAX, F_RNG_R,
    H_BAD_CLIP, H_BAD_VERT, H_CLIPPED,
    H_GNSS_V, H_GNSS_VZ, H_HGT_T, H_RESET_T, H_RESETS, H_RNG_D, H_RNG_T, H_VA_GOOD_T, K_ACC_B_LIM, K_ACC_B_NOISE,
    K_ACC_NOISE, K_ACC_NOISE_NOM, K_BARO_BRW, K_G, K_GPSB_SD, K_GPSB_TAU, K_GYR_B_LIM, K_GYR_B_NOISE, K_GYR_NOISE,
    K_PREDICT_DT, MEAS_BARO, MEAS_CLIP, MEAS_GNSS, MEAS_MAG, MEAS_RNG, N_E, N_F, N_K, N_Q, N_X, V_BARO, V_GPS_POS,
    V_GPS_VEL, V_RNG, X_BG, X_P, X_Q, X_V, advance, check_vertical_accel, fuse, fuse_gnss_queued,
    fuse_queued, fuse_scalar, fuse_zero_velocity, imu_step, new_health, new_vert, predict_cov, queue_next_t, queue_push,
    reintegrate, rot, still,
)
from .params import EkfParams

ALIGN_S = 1.0          # seconds of still IMU data averaged for the tilt (and compass heading) alignment
QUEUE_CAP = 256        # measurement queue rows (it holds the horizon's ~0.12 s: a few tens); grown if ever full
G0 = 9.80665

# gps_check_fail_flags bits (PX4 estimator_gps_status order)
GPS_FAIL_FIX, GPS_FAIL_NSATS, GPS_FAIL_PDOP, GPS_FAIL_HACC, GPS_FAIL_VACC, GPS_FAIL_SACC = 0, 1, 2, 3, 4, 5
GPS_FAIL_HDRIFT, GPS_FAIL_VDRIFT, GPS_FAIL_HSPD, GPS_FAIL_VSPD = 6, 7, 8, 9
# PX4's pre-flight strings for the first failing flag (Commander estimatorCheck)
GPS_FAIL_TEXT = {
    GPS_FAIL_FIX: "GPS fix too low", GPS_FAIL_NSATS: "not enough GPS Satellites", GPS_FAIL_PDOP: "GPS PDOP too high",
    GPS_FAIL_HACC: "GPS Horizontal Pos Error too high", GPS_FAIL_VACC: "GPS Vertical Pos Error too high",
    GPS_FAIL_SACC: "GPS Speed Accuracy too low", GPS_FAIL_HDRIFT: "GPS Horizontal Pos Drift too high",
    GPS_FAIL_VDRIFT: "GPS Vertical Pos Drift too high", GPS_FAIL_HSPD: "GPS Hor Speed Drift too high",
    GPS_FAIL_VSPD: "GPS Vert Speed Drift too high",
}
# EKF2_GPS_CHECK bit -> fail flag (bit 0 sats ... bit 8 vertical speed)
_CHECK_BITS = (GPS_FAIL_NSATS, GPS_FAIL_PDOP, GPS_FAIL_HACC, GPS_FAIL_VACC, GPS_FAIL_SACC, GPS_FAIL_HDRIFT,
               GPS_FAIL_VDRIFT, GPS_FAIL_HSPD, GPS_FAIL_VSPD)
# EKF2's aiding timeouts (constants in PX4's ekf, not parameters)
GNSS_DATA_TIMEOUT_S = 1.0   # no fix for 2 x GNSS_MAX_INTERVAL: "GNSS data stopped", fusion ends
# (and core.RESET_TIMEOUT_S: GNSS velocity and position rejected that long -> reset them to GNSS)
# A stale accelerometer: PX4's sensors module (DataValidator, VALUE_EQUAL_COUNT_DEFAULT) flags an IMU whose
# every axis repeats its last value this many samples running (a real sensor's noise never does); EKF2 does
# not hear of it and integrates the frozen sample, learning its error as tilt. vfc goes further: the filter
# treats a stale sample as clipped on every axis (BADACC_BIAS_PNOISE, no accel bias learning), so it does not
# learn from data it knows are frozen, and the estimate re-converges at once when the samples move again.
ACC_STALE_COUNT = 100
# EKF2's height timeout, bad vertical accelerometer and clipping checks: vfc.estimator.core (health)
VERT_SOURCES = {"baro": V_BARO, "gps_pos2": V_GPS_POS, "gps_vel2": V_GPS_VEL, "range": V_RNG}  # -> Ekf.vert row
SCALAR_NAME = {MEAS_BARO: "baro", MEAS_MAG: "heading", MEAS_RNG: "range"}
GNSS_NAMES = ("gps_vel0", "gps_vel1", "gps_vel2", "gps_pos0", "gps_pos1", "gps_pos2")  # core.fuse_gnss rows
SCALAR_RATIO = {MEAS_BARO: "hgt_test_ratio", MEAS_MAG: "hdg_test_ratio", MEAS_RNG: "rng_test_ratio"}


def geo_field(lat: float, lon: float, alt_m: float, epoch: float = 2026.0) -> tuple[float, float, float]:
    """(declination rad, horizontal and vertical field gauss) at home from the WMM (EKF2_DECL_TYPE geo lookup)."""
    from pygeomag import GeoMag

    r = GeoMag().calculate(glat=lat, glon=lon, alt=alt_m / 1000.0, time=epoch, allow_date_outside_lifespan=True)
    return math.radians(r.d), r.h * 1e-5, r.z * 1e-5


@dataclass
class EkfStatus:
    """One record the commander's checks, the telemetry and the logs all read."""

    tilt_aligned: bool = False
    yaw_aligned: bool = False
    gps_checks_passed: bool = False
    gnss_fusing: bool = False
    gps_fail_flags: int = 1 << GPS_FAIL_FIX
    at_rest: bool = False
    vel_test_ratio: float = 0.0
    pos_test_ratio: float = 0.0
    hgt_test_ratio: float = 0.0
    hdg_test_ratio: float = 0.0
    rng_test_ratio: float = 0.0
    last_aid_t: float = -math.inf
    resets: int = 0            # EKF2-style resets to GNSS/baro after a fusion timeout (PX4's reset counters)
    last_reset: str = ""       # what the latest one reset
    bad_acc_vertical: bool = False  # EKF2 fault_status bad_acc_vertical (ESTIMATOR_STATUS ACCEL_ERROR)
    last_range: tuple[float, float] | None = None  # (t, distance m) of the range finder's last valid reading
    bad_acc_clipping: bool = False  # EKF2 fault_status bad_acc_clipping (also ACCEL_ERROR)
    clipped: int = 0                # accelerometer samples that clipped (any axis) since the start
    accel_stale: bool = False       # the accelerometer repeated itself ACC_STALE_COUNT samples running
    innovations: dict = field(default_factory=dict)  # kind -> (t, innovation, variance, ratio)

    @property
    def gps_glitch(self) -> bool:
        """ESTIMATOR_STATUS's GPS_GLITCH (EKF2: the GNSS velocity or position innovation rejected), while
        GNSS is fused: a receiver that went silent leaves stale ratios, not a glitch."""
        return self.gnss_fusing and (self.vel_test_ratio > 1.0 or self.pos_test_ratio > 1.0)


class Ekf:
    def __init__(self, prm: EkfParams, home: tuple[float, float, float], gravity: float = G0):
        self.prm = prm
        self.home = home
        self.g = gravity
        self.k = np.zeros(N_K)
        self.fk = np.zeros(N_F)
        self.set_params(prm)
        self.X = np.zeros(N_X)
        self.X[X_Q] = 1.0
        self.P = np.zeros((N_E, N_E))
        self.out = self.X.copy()
        self.buf = np.zeros((BUF_CAP, 8))  # t, dt, gyro x3, acc x3
        self.idx = np.zeros(2, np.int64)  # ring buffer head, and samples not yet at the fusion horizon
        self._acc = np.array([0.0, 0.0, 0.0, 0.0, -math.inf])  # delta-v sum, dt sum, horizon time
        self.t = 0.0    # newest IMU time
        self.t_delayed = -math.inf
        self.queue = np.zeros((QUEUE_CAP, N_Q))  # measurements waiting for the horizon (core.queue_push)
        self.qi = np.zeros(2, np.int64)           # [oldest pending row, end]
        self.status = EkfStatus()
        self.innovation_log: list[tuple] | None = None  # set to a list to keep every innovation
        self.landed = True  # the land detector's verdict, set by the vehicle (EKF2's in_air from land_detected)
        self.decl, self.mag_h, self._mag_v = geo_field(*home)
        self._set_fusion_figures()
        self.gyro = np.zeros(3)
        self._align: dict[str, list] = {"acc": [], "gyro": [], "mag": [], "baro": []}
        self._align_dt = 0  # the sum of the still samples' dt in _align["acc"], in their order
        self.baro_ref = math.nan
        self._gps_ok_since = math.nan
        self._gps_prev: tuple | None = None
        self._drift = np.zeros(6)  # low-passed GNSS position rate NEU and velocity NED, m/s
        # the time (fusion horizon) each aiding last passed its gate, for EKF2's timeouts and resets: in self.health
        self._gnss_t = -math.inf  # time of validity of the newest fix queued
        self._gnss_z: tuple | None = None  # the newest fix fused (n, e, d, vn, ve, vd)
        self._gnss_res = np.zeros((6, 4))  # its fusions (core.fuse_gnss)
        self.health = new_health()  # EKF2's height timeout, bad vertical accel and clip checks (core.H_*)
        self.vert = new_vert()      # the newest vertical innovations they read (core.V_*)
        self._mask = ALL_STATES.copy()  # fusion gain mask (accel bias axes out while inhibited), in place
        self._hgt_resets = 0        # health[H_RESETS] already counted in status.resets
        self._acc_last = [math.nan] * 3  # the previous accelerometer sample and how often it repeated
        self._acc_same = 0
        self._warm_up()

    def _warm_up(self) -> None:
        """Load every compiled kernel now, on scratch copies, not on the first paced tick (loading them from
        the numba cache takes tenths of a second: a `vfc run` vehicle would answer its first commands late)."""
        X, P, out, buf = self.X.copy(), np.eye(N_E) * 1e-4, self.out.copy(), self.buf[:4].copy()
        idx, acc, z3 = np.zeros(2, np.int64), np.array([0.0, 0.0, 0.0, 0.0, -math.inf]), np.zeros(3)
        imu_step(X, P, out, buf, idx, acc, z3, z3, 0.0, 0.0025, -1.0, math.inf, self.k, self.g)
        advance(X, P, buf, idx, acc, -1.0, math.inf, self.k, self.g)
        predict_cov(P, X, z3, 0.01, self.k, 1.0)
        H = np.zeros(N_E)
        H[E_P + 2] = 1.0
        fuse(X, P, H, 0.0, 1.0, 5.0, self.k, ALL_STATES)
        fuse_scalar(MEAS_MAG, 0.2, 0.0, 0.4, X, P, self.k, self.fk, ALL_STATES)
        hh, vert, mask, k = new_health(), new_vert(), ALL_STATES.copy(), self.k.copy()
        for kind in (MEAS_BARO, MEAS_CLIP):
            fuse_queued(kind, 1.0, 0.0025, 0.0, X, P, k, self.fk, hh, vert, mask, 0.0)
        check_vertical_accel(hh, vert, mask, k, 0.0)
        fuse_gnss_queued(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, X, P, k, self.fk, hh, vert, mask, np.zeros((6, 4)), 0.0)
        reintegrate(X, buf, 0, 0, buf.shape[0], self.g, out)
        queue, qi = np.zeros((2, N_Q)), np.zeros(2, np.int64)
        queue_push(queue, qi, 0.0, MEAS_BARO, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        queue_next_t(queue, qi)

    def set_params(self, prm: EkfParams) -> None:
        self.prm = prm
        k = self.k
        k[K_GYR_NOISE], k[K_ACC_NOISE] = prm.EKF2_GYR_NOISE, prm.EKF2_ACC_NOISE
        k[K_ACC_NOISE_NOM] = prm.EKF2_ACC_NOISE
        if hasattr(self, "status") and self.status.bad_acc_vertical:  # EKF2's bad-accelerometer noise stays
            k[K_ACC_NOISE] = BADACC_BIAS_PNOISE
        k[K_GYR_B_NOISE], k[K_ACC_B_NOISE] = prm.EKF2_GYR_B_NOISE, prm.EKF2_ACC_B_NOISE
        k[K_GPSB_SD], k[K_GPSB_TAU] = prm.VFC_EKF_GPSB_SD, prm.VFC_EKF_GPSB_TAU
        k[K_PREDICT_DT] = prm.EKF2_PREDICT_US * 1e-6
        k[K_G] = self.g if hasattr(self, "g") else G0
        k[K_GYR_B_LIM], k[K_ACC_B_LIM] = prm.EKF2_GYR_B_LIM, prm.EKF2_ABL_LIM
        k[K_BARO_BRW] = prm.VFC_EKF_BARO_BRW
        self.horizon = prm.EKF2_GPS_DELAY * 1e-3 + 0.005
        mask = 1 << GPS_FAIL_FIX  # the fail flags EKF2_GPS_CHECK asks for (and the fix type's, always)
        for i, bit in enumerate(_CHECK_BITS):
            if prm.EKF2_GPS_CHECK & (1 << i):
                mask |= 1 << bit
        self._gps_check_mask = mask
        if hasattr(self, "mag_h"):
            self._set_fusion_figures()

    def _set_fusion_figures(self) -> None:
        """The scalar fusions' noise variances and gates (vfc.estimator.core.fuse_scalar), computed here."""
        p, fk = self.prm, self.fk
        fk[F_BARO_R], fk[F_BARO_GATE] = p.EKF2_BARO_NOISE ** 2, p.EKF2_BARO_GATE
        fk[F_MAG_R], fk[F_HDG_GATE] = (p.EKF2_MAG_NOISE / self.mag_h) ** 2, p.EKF2_HDG_GATE
        fk[F_RNG_R], fk[F_RNG_GATE] = p.EKF2_RNG_NOISE ** 2, p.EKF2_RNG_GATE
        fk[F_RNG_HMAX], fk[F_MIN_RNG], fk[F_DECL] = p.EKF2_RNG_A_HMAX, p.EKF2_MIN_RNG, self.decl
        fk[F_GPS_VZ_R] = (p.EKF2_GPS_V_NOISE * 1.6) ** 2
        fk[F_GPS_V_NOISE], fk[F_GPS_V_GATE] = p.EKF2_GPS_V_NOISE, p.EKF2_GPS_V_GATE
        fk[F_GPS_P_NOISE], fk[F_GPS_P_GATE] = p.EKF2_GPS_P_NOISE, p.EKF2_GPS_P_GATE
        rv, rp = p.EKF2_GPS_V_NOISE ** 2, p.EKF2_GPS_P_NOISE ** 2
        fk[F_RESET_RV], fk[F_RESET_RVD], fk[F_RESET_RP] = rv, rv * 1.6 ** 2, rp

    # ---- measurements in -----------------------------------------------------------
    def _push(self, t: float, kind: int, data) -> None:
        if t < self.t_delayed:
            return  # older than the fusion horizon: too late to use
        d = (data, 0.0, 0.0, 0.0, 0.0, 0.0) if kind in (MEAS_BARO, MEAS_RNG) else tuple(data) + (0.0,) * (6 - len(data))
        while not queue_push(self.queue, self.qi, t, kind, *d):
            self.queue = np.concatenate([self.queue, np.zeros_like(self.queue)])

    def _pop(self) -> tuple[int, object]:
        """The oldest pending measurement: (kind, data as _push took it)."""
        j = int(self.qi[0])
        self.qi[0] = j + 1
        row = self.queue[j].tolist()
        kind = int(row[1])
        if kind == MEAS_BARO or kind == MEAS_RNG:
            return kind, row[2]
        if kind == MEAS_CLIP:
            return kind, (int(row[2]), row[3])
        return kind, tuple(row[2:5] if kind == MEAS_MAG else row[2:8])

    def baro(self, s: np.ndarray) -> None:
        if not self.status.tilt_aligned:
            self._align["baro"].append(s[B_ALT])
            return
        self._push(s[0], MEAS_BARO, s[B_ALT] - self.baro_ref)

    def mag(self, s: np.ndarray) -> None:
        if not self.status.tilt_aligned:
            self._align["mag"].append(s[M_FIELD:M_FIELD + 3].copy())
            return
        self._push(s[0], MEAS_MAG, s[M_FIELD:M_FIELD + 3].copy())

    def rng(self, s: np.ndarray) -> None:
        if s[R_VALID] > 0:
            self.health[H_RNG_T], self.health[H_RNG_D] = s[0], s[R_DIST]
            self.status.last_range = (float(s[0]), float(s[R_DIST]))
        if self.status.tilt_aligned and s[R_VALID] > 0:
            self._push(s[0], MEAS_RNG, s[R_DIST])

    def gnss(self, s: np.ndarray, now: float) -> None:
        """A fix that reached the autopilot at `now`; its time of validity is now - EKF2_GPS_DELAY."""
        t = now - self.prm.EKF2_GPS_DELAY * 1e-3
        neu = self.gnss_neu(s)
        self._gnss_checks(s, t, neu)
        if not self.status.gps_checks_passed or s[G_FIX] < 3 or not self.status.tilt_aligned:
            return
        self._push(t, MEAS_GNSS, self.gnss_row(s, neu))
        self._gnss_t = t

    def gnss_neu(self, s: np.ndarray) -> tuple:
        """A fix's (north, east, up) about home."""
        return global_to_local(self.home, s[G_LAT], s[G_LON], s[G_ALT])

    @staticmethod
    def gnss_row(s: np.ndarray, neu: tuple) -> tuple:
        """The measurement a fix gives the filter: (n, e, d, vn, ve, vd) about home (neu: gnss_neu's)."""
        return neu[0], neu[1], -neu[2], s[G_VEL], s[G_VEL + 1], s[G_VEL + 2]

    def gnss_queued(self, s: np.ndarray, now: float, neu: tuple) -> None:
        """`gnss` for a fix the compiled IMU tick at `now` queued (its gnss_row: Sensing.compiled_args prepares
        that only once the checks have passed, for a 3D fix): the checks, then the newest fix's time."""
        t = now - self.prm.EKF2_GPS_DELAY * 1e-3
        self._gnss_checks(s, t, neu)
        self._gnss_t = t

    def _gnss_checks(self, s: np.ndarray, t: float, neu: tuple) -> None:
        """PX4's GNSS quality checks on a fix valid at t (neu: its gnss_neu)."""
        p = self.prm
        flags = 0
        if s[G_FIX] < 3:
            flags |= 1 << GPS_FAIL_FIX
        checks = ((GPS_FAIL_NSATS, s[G_SATS] < p.EKF2_REQ_NSATS),
                  (GPS_FAIL_PDOP, math.hypot(s[G_HDOP], s[G_VDOP]) > p.EKF2_REQ_PDOP),
                  (GPS_FAIL_HACC, s[G_EPH] > p.EKF2_REQ_EPH), (GPS_FAIL_VACC, s[G_EPV] > p.EKF2_REQ_EPV),
                  (GPS_FAIL_SACC, s[G_SACC] > p.EKF2_REQ_SACC))
        for bit, bad in checks:
            flags |= (1 << bit) if bad else 0
        # drift checks (PX4: only while at rest): the position rate and the velocity, each low-passed
        # as a vector (10 s time constant), then their horizontal norms and vertical magnitudes
        n, e, up = neu
        if self._gps_prev is not None and self.status.at_rest and s[G_FIX] >= 3:
            t0, n0, e0, u0 = self._gps_prev
            dt = t - t0
            if dt > 0:
                a = min(dt / 10.0, 1.0)
                raw = np.array([(n - n0) / dt, (e - e0) / dt, (up - u0) / dt, s[G_VEL], s[G_VEL + 1], s[G_VEL + 2]])
                self._drift = (1 - a) * self._drift + a * raw
            d = self._drift
            metrics = (math.hypot(d[0], d[1]), abs(d[2]), math.hypot(d[3], d[4]), abs(d[5]))
            lim = (p.EKF2_REQ_HDRIFT, p.EKF2_REQ_VDRIFT, p.EKF2_REQ_HDRIFT, p.EKF2_REQ_VDRIFT)
            for bit, v, lo in zip((GPS_FAIL_HDRIFT, GPS_FAIL_VDRIFT, GPS_FAIL_HSPD, GPS_FAIL_VSPD), metrics, lim):
                flags |= (1 << bit) if v > lo else 0
        self._gps_prev = (t, n, e, up)
        flags &= self._gps_check_mask
        st = self.status
        st.gps_fail_flags = flags
        if st.gps_checks_passed:
            return
        if flags:
            self._gps_ok_since = math.nan
        elif math.isnan(self._gps_ok_since):
            self._gps_ok_since = t
        elif t - self._gps_ok_since >= max(1.0, p.EKF2_REQ_GPS_H):
            st.gps_checks_passed = True

    # ---- IMU: prediction, fusion at the horizon, output --------------------------------
    def _stale(self, acc: np.ndarray) -> bool:
        """PX4's stale-data check on the accelerometer (ACC_STALE_COUNT identical samples running). Only the
        Python IMU tick runs it: a sample can repeat only under an injected fault, which keeps the compiled
        ticks off (Sensing.compiled_ok), and noise never repeats all three axes."""
        a = acc.tolist()  # (a list compare: a tenth of np.array_equal's cost, and NaN never equals)
        same = a == self._acc_last
        self._acc_same = self._acc_same + 1 if same else 0
        if not same:
            self._acc_last = a
        self.status.accel_stale = self._acc_same >= ACC_STALE_COUNT
        return self.status.accel_stale

    def samples_live(self) -> None:
        """The compiled IMU ticks are about to run: they run only with no sensor fault set, on samples that
        move (noise), so the stale count starts again."""
        self._acc_same = 0
        self.status.accel_stale = False

    def imu(self, s: np.ndarray) -> None:
        gyro, acc, dt, t = s[I_GYRO:I_GYRO + 3], s[I_ACC:I_ACC + 3], s[I_DT], s[I_T]
        self.t = t
        clip = int(s[I_CLIP]) | (7 if self._stale(acc) else 0)
        if clip and self.status.tilt_aligned:
            self._push(t, MEAS_CLIP, (clip, dt))
        self.status.at_rest = self.landed and bool(still(gyro, acc, self.g))
        if not self.status.tilt_aligned:
            self._try_align(s)
            return
        self.gyro = gyro - self.X[X_BG:X_BG + 3]
        horizon_t = t - self.horizon
        due = imu_step(self.X, self.P, self.out, self.buf, self.idx, self._acc, gyro, acc, t, dt, horizon_t,
                       queue_next_t(self.queue, self.qi), self.k, self.g)
        self._horizon(due, False, horizon_t, True)

    def resume(self, corrected: bool) -> None:
        """Go on with the IMU step the compiled tick (core.imu_predict) paused at a GNSS fix: from that fix on."""
        self._horizon(True, corrected, self.t - self.horizon, False)

    def _horizon(self, due: bool, corrected: bool, horizon_t: float, zero_vel: bool) -> None:
        """The fusion horizon's run to horizon_t, fusing what it reaches (zero_vel: the zero-velocity fusion
        may be due at the first stop; not when going on from a pause, where it was), then the output."""
        q, qi = self.queue, self.qi
        while due:
            self.t_delayed = self._acc[4]
            if zero_vel and self.status.at_rest and not self.status.gnss_fusing:
                fuse_zero_velocity(self.X, self.P, self.k, self._mask)
            zero_vel = True
            while qi[0] < qi[1] and q[qi[0], 0] <= self.t_delayed:
                kind, data = self._pop()
                self._fuse(kind, data)
                corrected = corrected or kind != MEAS_CLIP
            due = advance(self.X, self.P, self.buf, self.idx, self._acc, horizon_t, queue_next_t(q, qi),
                          self.k, self.g)
        self.t_delayed = self._acc[4]
        if self.status.gnss_fusing and self.t_delayed - self._gnss_t > GNSS_DATA_TIMEOUT_S:
            self.status.gnss_fusing = False  # EKF2: "GNSS data stopped"; dead reckoning from here
        if corrected:
            n = int(self.idx[1])
            reintegrate(self.X, self.buf, (int(self.idx[0]) - n) % BUF_CAP, n, BUF_CAP, self.g, self.out)

    def _record(self, kind: str, innov: float, var: float, ratio: float, vert: bool = True) -> None:
        self.status.innovations[kind] = (self.t_delayed, innov, var, ratio)
        row = VERT_SOURCES.get(kind) if vert else None
        if row is not None:  # a vertical innovation: the bad vertical accelerometer check reads it there
            self.vert[row, 0], self.vert[row, 1], self.vert[row, 2] = self.t_delayed, innov, var
        if self.innovation_log is not None:
            self.innovation_log.append((kind, self.t_delayed, innov, var, ratio))

    def _fuse(self, kind: int, data) -> None:
        if kind == MEAS_GNSS:
            reset = fuse_gnss_queued(*data, self.X, self.P, self.k, self.fk, self.health, self.vert, self._mask,
                                     self._gnss_res, self.t_delayed)
            self.gnss_fused(data, self._gnss_res.tolist(), reset)
            return
        if kind == MEAS_MAG:
            d = (data[0], data[1], data[2])
        elif kind == MEAS_CLIP:
            d = (float(data[0]), data[1], 0.0)
        else:
            d = (data, 0.0, 0.0)
        self.gnss_velocity_for_resets()
        fused, innov, var, ratio = fuse_queued(kind, *d, self.X, self.P, self.k, self.fk, self.health, self.vert,
                                               self._mask, self.t_delayed)
        if fused:
            self.record_scalar(kind, innov, var, ratio)
        self._sync_health()

    def gnss_velocity_for_resets(self) -> None:
        """The GNSS vertical velocity a height reset takes (the newest fix fused, while GNSS fuses) into health."""
        gnss = self.status.gnss_fusing and self._gnss_z is not None
        self.health[H_GNSS_V] = 1.0 if gnss else 0.0
        self.health[H_GNSS_VZ] = self._gnss_z[5] if gnss else 0.0

    def _sync_health(self) -> list[float]:
        """The status flags and reset counter from the compiled health checks' state (after fusions); returns
        that state as floats."""
        h, st = self.health.tolist(), self.status
        st.bad_acc_vertical = bool(h[H_BAD_VERT])
        st.bad_acc_clipping = bool(h[H_BAD_CLIP])
        st.clipped = int(h[H_CLIPPED])
        n = int(h[H_RESETS])
        if n != self._hgt_resets:
            st.resets += n - self._hgt_resets
            self._hgt_resets = n
            st.last_reset = "height to the barometer"
            # the reset follows its barometer fusion's record at the same horizon time: the ratio reads 0 then
            if st.innovations.get("baro", (math.inf,))[0] <= h[H_RESET_T]:
                st.hgt_test_ratio = 0.0
        return h

    def record_scalar(self, kind: int, innov: float, var: float, ratio: float) -> None:
        """The status of a barometer, compass or range fusion (vfc.estimator.core.fuse_queued's result; that
        kept self.vert's row)."""
        setattr(self.status, SCALAR_RATIO[kind], ratio)
        self._record(SCALAR_NAME[kind], innov, var, ratio, vert=False)

    def record_fusions(self, rec: list) -> None:
        """record_scalar for the compiled ticks' fusions (core.imu_predict's rec rows: horizon time, innovation,
        variance, test ratio, 1 if fused), each at its own horizon time (no innovation log on that path)."""
        st = self.status
        for kind in (MEAS_BARO, MEAS_MAG, MEAS_RNG):
            r = rec[kind]
            if r[4]:
                setattr(st, SCALAR_RATIO[kind], r[3])
                st.innovations[SCALAR_NAME[kind]] = (r[0], r[1], r[2], r[3])

    def gnss_fused(self, z: tuple, res: list, reset: bool) -> None:
        """The status of a fix's fusion (core.fuse_gnss_queued: res its rows, reset whether it reset the velocity
        and position to the fix) at the horizon time t_delayed: the records, the test ratios, the aiding time,
        the reset's counter."""
        st, now = self.status, self.t_delayed
        st.gnss_fusing = True
        self._gnss_z = z
        pos_ratio = vel_ratio = 0.0
        used = False
        for i, (innov, var, ratio, ok) in enumerate(res):
            if i < 3:
                vel_ratio = max(vel_ratio, ratio)
            elif i < 5:
                pos_ratio = max(pos_ratio, ratio)
            used |= ok > 0
            self._record(GNSS_NAMES[i], innov, var, ratio, vert=False)  # (the fusion kept self.vert's rows)
        st.vel_test_ratio, st.pos_test_ratio = vel_ratio, pos_ratio
        if used:
            st.last_aid_t = now
        if reset:  # EKF2's shouldResetGpsFusion, after RESET_TIMEOUT_S of rejected GNSS
            st.last_aid_t = now
            st.vel_test_ratio = st.pos_test_ratio = 0.0
            st.resets += 1
            st.last_reset = "velocity and position to GNSS"
        self._sync_health()

    # ---- alignment ------------------------------------------------------------------
    def _try_align(self, s: np.ndarray) -> None:
        a = self._align
        gyro, acc = s[I_GYRO:I_GYRO + 3], s[I_ACC:I_ACC + 3]
        still = (0.8 * self.g < np.linalg.norm(acc) < 1.2 * self.g) and np.linalg.norm(gyro) < math.radians(15)
        if not still:
            for v in a.values():
                v.clear()
            self._align_dt = 0
            return
        a["acc"].append((s[I_DT], acc.copy()))
        a["gyro"].append(gyro.copy())
        self._align_dt += s[I_DT]
        if self._align_dt < ALIGN_S or len(a["mag"]) < 5 or len(a["baro"]) < 5:
            return
        f = np.mean([v for _, v in a["acc"]], axis=0)
        roll = math.atan2(-f[1], -f[2])
        pitch = math.atan2(f[0], math.hypot(f[1], f[2]))
        m = np.mean(a["mag"], axis=0)
        # tilt-compensate the field (body -> level frame), then heading = bearing + declination
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        mx = cp * m[0] + sp * sr * m[1] + sp * cr * m[2]
        my = cr * m[1] - sr * m[2]
        yaw = math.atan2(-my, mx) + self.decl
        from sim.frames import quat_from_euler

        self.X[X_Q:X_Q + 4] = quat_from_euler(roll, pitch, yaw)
        self.X[X_V:X_V + 3] = 0.0
        self.X[X_P:X_P + 3] = 0.0
        self.X[X_BG:X_BG + 3] = np.mean(a["gyro"], axis=0)  # at rest the gyro reads its bias (and Earth rate)
        self.baro_ref = float(np.mean(a["baro"]))
        p = self.prm
        tilt_sd = p.EKF2_ABIAS_INIT / self.g  # the accel bias tilts the gravity vector the alignment sees
        incl = math.atan2(abs(self._mag_v), self.mag_h)
        head_sd = math.hypot(p.EKF2_MAG_NOISE / self.mag_h / math.sqrt(len(a["mag"])), tilt_sd * math.tan(incl))
        gyr_sd = p.EKF2_GYR_NOISE * math.sqrt(self.k[K_PREDICT_DT] / ALIGN_S)  # of the at-rest average
        P = np.zeros((N_E, N_E))
        for i in range(3):
            P[E_TH + i, E_TH + i] = (tilt_sd if i < 2 else min(2.0 * head_sd, p.EKF2_ANGERR_INIT)) ** 2
            P[E_V + i, E_V + i] = 0.5 ** 2
            # the height datum is where the vehicle sits now: exact by definition; the baro's
            # reference (the mean of the alignment samples) carries their noise as its bias
            P[E_P + i, E_P + i] = 10.0 ** 2 if i < 2 else 1e-6
            P[E_BG + i, E_BG + i] = min(p.EKF2_GBIAS_INIT, 2.0 * gyr_sd) ** 2
            P[E_BA + i, E_BA + i] = p.EKF2_ABIAS_INIT ** 2
            sd = p.VFC_EKF_GPSB_SD * (2.0 if i == 2 else 1.0)
            P[E_BN + i, E_BN + i] = sd * sd
        P[E_BB, E_BB] = p.EKF2_BARO_NOISE ** 2 / len(a["baro"])
        # The alignment levels the *measured* specific force, so the tilt error is the accel bias seen
        # as gravity: dth x e3 = -R dba / g, i.e. dth_n = (R dba)_e / g, dth_e = -(R dba)_n / g. The compass
        # heading is tilt-compensated with that tilt, so its error follows: dth_d = -(Hn dth_n + He dth_e)
        # + compass noise (H of the heading measurement). Without these correlations the filter would
        # later learn "tilt = bias / g" and halve a variance that is really all still there.
        r = rot(self.X[X_Q:X_Q + 4])
        mw = (self.mag_h * math.cos(self.decl), self.mag_h * math.sin(self.decl), self._mag_v)
        hn, he = -mw[0] * mw[2] / self.mag_h ** 2, -mw[1] * mw[2] / self.mag_h ** 2
        A = np.zeros((3, 3))
        A[0] = r[1] / self.g
        A[1] = -r[0] / self.g
        A[2] = -(hn * A[0] + he * A[1])
        pb = P[E_BA:E_BA + 3, E_BA:E_BA + 3]
        # plus the white noise of the averaged accel (tilt) and compass (heading) samples
        noise = p.EKF2_MAG_NOISE / self.mag_h / math.sqrt(len(a["mag"]))
        tilt_noise = p.EKF2_ACC_NOISE * math.sqrt(self.k[K_PREDICT_DT] / ALIGN_S) / self.g
        B = np.array([[1.0, 0.0], [0.0, 1.0], [-hn, -he]])
        P[E_TH:E_TH + 3, E_TH:E_TH + 3] = (A @ pb @ A.T + tilt_noise ** 2 * (B @ B.T)
                                           + np.diag([0.0, 0.0, noise ** 2]))
        P[E_TH:E_TH + 3, E_BA:E_BA + 3] = A @ pb
        P[E_BA:E_BA + 3, E_TH:E_TH + 3] = (A @ pb).T
        self.P[:, :] = 0.5 * (P + P.T)
        self.out[:] = self.X
        self.t_delayed = s[I_T]
        self._acc[4] = s[I_T]
        self.status.tilt_aligned = True
        self.status.yaw_aligned = True
        self.health[H_HGT_T] = self.health[H_VA_GOOD_T] = s[I_T]  # the height datum is set here
        self.gyro = gyro - self.X[X_BG:X_BG + 3]
        for v in a.values():
            v.clear()
        self._align_dt = 0

    # ---- outputs ----------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        return self.out[X_Q:X_Q + 4]

    @property
    def vel(self) -> np.ndarray:
        return self.out[X_V:X_V + 3]

    @property
    def pos(self) -> np.ndarray:
        return self.out[X_P:X_P + 3]

    @property
    def pos_h_sigma(self) -> float:
        """EKF2's pos_horiz_accuracy, sqrt(P_nn + P_ee) (what the failure detectors read at 20 Hz: one figure,
        not sigmas' five)."""
        P = self.P
        return math.sqrt(P[E_P, E_P] + P[E_P + 1, E_P + 1])

    def sigmas(self) -> dict[str, float]:
        """1-sigma accuracies (EKF2's pos_horiz_accuracy is sqrt(P_nn + P_ee))."""
        d = self.P.diagonal().tolist()  # (floats: cheaper than numpy scalars here, the same values)
        return {"pos_h": math.sqrt(d[E_P] + d[E_P + 1]), "pos_v": math.sqrt(d[E_P + 2]),
                "vel_h": math.sqrt(d[E_V] + d[E_V + 1]), "vel_v": math.sqrt(d[E_V + 2]),
                "att": math.sqrt(d[E_TH] + d[E_TH + 1] + d[E_TH + 2])}

    def dist_bottom(self, now: float) -> float:
        """Height above the ground from the range finder's last valid reading (tilt-corrected, minus its reading
        on the ground EKF2_MIN_RNG), as PX4's dist_bottom; NaN without a reading in the last second."""
        r = self.status.last_range
        if r is None or now - r[0] > 1.0:
            return math.nan
        return r[1] * rot(self.out[X_Q:X_Q + 4])[2, 2] - self.prm.EKF2_MIN_RNG

    @property
    def local_position_valid(self) -> bool:
        """Valid while aided, and for EKF2_NOAID_TOUT of dead reckoning after the last fused fix."""
        return self.t_delayed - self.status.last_aid_t < self.prm.EKF2_NOAID_TOUT
