"""The excitation of ``pvfc identify``: smooth multi-sines, tracked on a plant, recorded.

Each joint follows q_r,i(t) = q0_i + s(t) sum_k (b_ik / w_k) sin(w_k t + phi_ik), a finite
Fourier series (w_k = 2 pi k f0, k = 1..K: :data:`FUNDAMENTAL`, :data:`HARMONICS`) with seeded
random coefficients and phases, one set per joint, faded in and out by a quintic s(t) over
:data:`RAMP` seconds so the arm starts and ends at rest. The series is scaled per joint to stay
within :data:`POSITION_FRACTION` of the joint's half range around q0 (clipped so the band fits),
:data:`VELOCITY_FRACTION` of its speed limit (at most :data:`MAX_SPEED`), and the model's
torque for it within :data:`TORQUE_FRACTION` of the effort limit. The fundamental dominates the
velocity (b_i1 is the largest coefficient), so each joint spends most of the run moving
(|q'| well away from 0) and its Coulomb friction is observable.

The tracking law is the model's inverse dynamics along the reference plus a position loop on
the *measured* positions (no velocity is measured: the damping acts on a dirty derivative of
q), clipped at the effort limits; the *commanded* torque (after the clip) is recorded. What the
identification uses is the measured q and that torque only, so a poor tracking costs accuracy
of nothing but the excitation's shape.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from pvfc.exceptions import ConfigError

#: fundamental frequency f0 [Hz] and number of harmonics K of the multi-sine
FUNDAMENTAL = 0.4
HARMONICS = 4
#: fade-in / fade-out time [s]
RAMP = 0.4
#: amplitude bounds: fraction of the half range, of the speed limit, of the effort limit
POSITION_FRACTION = 0.35
VELOCITY_FRACTION = 0.5
TORQUE_FRACTION = 0.6
#: largest reference speed [rad/s] (joints without a speed limit, and a cap on all)
MAX_SPEED = 1.5
#: largest band half-width [rad] on a joint without position limits
FREE_AMPLITUDE = 0.8
#: the position loop's natural frequency [rad/s] (per joint, scaled by M_ii(q0))
TRACKING_RATE = 25.0
#: bandwidth of the dirty derivative that damps the position loop [1/s]
DERIVATIVE_BANDWIDTH = 150.0


class Recording(NamedTuple):
    """What an excitation run recorded, one row per control sample.

    Attributes:
        t: sample times (N,) [s], t_k = k T.
        q: measured joint positions (N, n) [rad] (the sensor's reading at t_k).
        tau: commanded torque (N, n) [N m], held from t_k to t_k+1.
        period: the control period T [s].
        q_ref: the reference (N, n) [rad], for the report.
        diverged: the plant left the safe range and the run stopped early.
    """

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    period: float
    q_ref: np.ndarray
    diverged: bool = False


def _smoothstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic 10x^3 - 15x^4 + 6x^5 on [0, 1] (clipped) and its first two derivatives."""
    x = np.clip(x, 0.0, 1.0)
    s = x**3 * (10 - 15 * x + 6 * x**2)
    ds = 30 * x**2 * (1 - x) ** 2
    dds = 60 * x * (1 - x) * (1 - 2 * x)
    return s, ds, dds


class MultiSine:
    """The reference trajectory of the module docstring (positions, velocities, accelerations).

    Args:
        robot: the controller's :class:`pvfc.robot.Robot` (limits, model for the torque bound).
        q0: centre posture (n,) [rad].
        duration: length of the excitation [s] (> 2 x RAMP).
        seed: seed of the coefficients and phases.
        limits: the limits in force (``lower``, ``upper``, ``velocity``, ``effort``, (n,) each;
            a :class:`pvfc.drivers.base.RobotLimits`), default the robot's.
        hold_centre: keep the centre at q0 (a real arm starts there) and shrink a joint's band
            instead, to 0.9 x its distance to the nearer limit.
    """

    def __init__(self, robot: Any, q0: np.ndarray, duration: float, seed: int = 0, *,
                 limits: Any = None, hold_centre: bool = False) -> None:
        n = robot.n
        if not (math.isfinite(duration) and duration > 2.5 * RAMP):
            raise ConfigError(f"identify: the excitation must last more than {2.5 * RAMP:g} s; "
                              f"got {duration}")
        self.duration = float(duration)
        rng = np.random.default_rng([int(seed), 28])
        k = np.arange(1, HARMONICS + 1)
        self.w = 2.0 * math.pi * FUNDAMENTAL * k  # (K,)
        # velocity coefficients: the fundamental dominates (the joint keeps moving)
        b = rng.uniform(0.15, 0.4, size=(n, HARMONICS)) * rng.choice([-1.0, 1.0], (n, HARMONICS))
        b[:, 0] = rng.choice([-1.0, 1.0], n)
        self.b = b
        self.phi = rng.uniform(0.0, 2.0 * math.pi, size=(n, HARMONICS))
        src = robot if limits is None else None
        lo = np.asarray(src.position_lower if src else limits.lower, float)
        hi = np.asarray(src.position_upper if src else limits.upper, float)
        fin = np.isfinite(lo) & np.isfinite(hi)
        half = np.where(fin, 0.5 * (np.where(fin, hi, 0) - np.where(fin, lo, 0)), np.inf)
        amp = np.where(fin, POSITION_FRACTION * half, FREE_AMPLITUDE)
        centre = np.asarray(q0, float).copy()
        if hold_centre:
            room = np.minimum(np.where(np.isfinite(lo), centre - lo, np.inf),
                              np.where(np.isfinite(hi), hi - centre, np.inf))
            amp = np.minimum(amp, 0.9 * room)
            if np.any(amp <= 1e-3):
                i = int(np.argmin(amp))
                raise ConfigError(f"identify: joint {robot.joint_names[i]!r} at "
                                  f"{centre[i]:.4g} rad is at its limits [{lo[i]:.4g}, "
                                  f"{hi[i]:.4g}] rad: no room to excite it; move the arm "
                                  "inside its range first")
        else:
            centre = np.where(fin, np.clip(centre, np.where(fin, lo, 0) + amp,
                                           np.where(fin, hi, 0) - amp), centre)
        self.centre = centre
        vlim = np.asarray(src.velocity_limit if src else limits.velocity, float)
        vmax = np.minimum(np.where(np.isfinite(vlim), VELOCITY_FRACTION * vlim, MAX_SPEED),
                          MAX_SPEED)
        t = np.linspace(0.0, 2.5 / FUNDAMENTAL, 2001)
        f, df, _ = self._series(t, np.ones(n))
        scale = np.minimum(amp / np.max(np.abs(f), axis=0), vmax / np.max(np.abs(df), axis=0))
        self.scale = scale
        # the fades add s' f to the speed: bound the whole trajectory (linear in the scale)
        tt = np.linspace(0.0, self.duration, 4001)
        q, qd, _ = self.at(tt)
        over = np.maximum(np.max(np.abs(qd), axis=0) / vmax,
                          np.max(np.abs(q - centre), axis=0) / amp)
        self.scale = self.scale / np.maximum(over, 1.0)
        # torque bound: shrink every joint's amplitude together until the model's torque fits
        effort = np.asarray(src.effort_limit if src else limits.effort, float)
        for _ in range(8):
            tt = np.linspace(0.0, self.duration, 200)
            q, qd, qdd = self.at(tt)
            tau = np.array([robot.rnea(q[i], qd[i], qdd[i]) for i in range(len(tt))])
            ratio = float(np.max(np.abs(tau) / (TORQUE_FRACTION * effort)))
            if ratio <= 1.0:
                break
            # gravity does not shrink with the amplitude: shrink by what the motion's part
            # (tau - g) must lose to fit beside the largest gravity along the band
            g = np.array([robot.gravity(qi) for qi in q])
            room = TORQUE_FRACTION * effort - np.max(np.abs(g), axis=0)
            dyn = np.max(np.abs(tau - g), axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                need = np.where(dyn > 0, dyn / np.maximum(room, 1e-9 * effort), 0.0)
            shrink = min(max(float(np.max(need)) * 1.05, ratio ** 0.5), 4.0)
            self.scale = self.scale / shrink
        else:
            raise ConfigError("identify: the excitation cannot keep the model's torque within "
                              f"{TORQUE_FRACTION:g} x the effort limits at this posture; "
                              "choose another robot.q0")

    def _series(self, t: np.ndarray, scale: np.ndarray):
        """f, f', f'' (len(t), n) of the unscaled Fourier series times ``scale``."""
        arg = t[:, None, None] * self.w[None, None, :] + self.phi[None]  # (N, n, K)
        coef = self.b / self.w  # position coefficients
        f = np.sum(coef * np.sin(arg), axis=2) * scale
        df = np.sum(self.b * np.cos(arg), axis=2) * scale
        ddf = -np.sum(self.b * self.w * np.sin(arg), axis=2) * scale
        return f, df, ddf

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_r, q_r', q_r'' at times t (N,) [s]: arrays (N, n) [rad], [rad/s], [rad/s^2]."""
        t = np.atleast_1d(np.asarray(t, float))
        f, df, ddf = self._series(t, self.scale)
        s1, d1, dd1 = _smoothstep(t / RAMP)
        s2, d2, dd2 = _smoothstep((self.duration - t) / RAMP)
        s = s1 * s2
        ds = (d1 * s2 - s1 * d2) / RAMP
        dds = (dd1 * s2 - 2 * d1 * d2 + s1 * dd2) / RAMP**2
        q = self.centre + s[:, None] * f
        qd = ds[:, None] * f + s[:, None] * df
        qdd = dds[:, None] * f + 2 * ds[:, None] * df + s[:, None] * ddf
        return q, qd, qdd


class TrackingLaw:
    """The excitation's tracking law (module docstring).

    Inverse dynamics along the reference plus a position loop on the measured q, damped on a
    dirty derivative, clipped at the effort limits.

    Args:
        robot: the controller's model.
        reference: the :class:`MultiSine` (its centre sets the loop's inertia M_ii).
        period: the nominal sample period [s] (the dirty derivative's filter).
        effort: the effort limits in force (n,) [N m] (default the robot's).
    """

    def __init__(self, robot: Any, reference: MultiSine, period: float,
                 effort: Any = None) -> None:
        M0 = np.diag(robot.mass(reference.centre))
        self.kp = TRACKING_RATE**2 * M0
        self.kd = 2.0 * TRACKING_RATE * M0
        self.effort = np.asarray(robot.effort_limit if effort is None else effort, float)
        self.ws = robot.workspace()
        self.fv, self.fc = np.asarray(robot.F_v), np.asarray(robot.F_c)
        self.eps = robot.coulomb_smoothing
        self.alpha = DERIVATIVE_BANDWIDTH * period / (1.0 + DERIVATIVE_BANDWIDTH * period)
        self.z_prev: np.ndarray | None = None
        self.vhat = np.zeros(robot.n)

    def __call__(self, z: np.ndarray, qr: np.ndarray, qdr: np.ndarray, qddr: np.ndarray,
                 dt: float) -> np.ndarray:
        """The torque (n,) [N m] at measured z [rad], reference (qr, qr', qr''), dt [s]."""
        if self.z_prev is not None and dt > 0:
            self.vhat += self.alpha * ((z - self.z_prev) / dt - self.vhat)
        self.z_prev = np.array(z, dtype=float)
        self.ws.set_q(z)
        tau = self.ws.rnea(qdr, qddr) + self.fv * qdr + self.fc * np.tanh(qdr / self.eps)
        tau = tau + self.kp * (qr - z) + self.kd * (qdr - self.vhat)
        return np.clip(tau, -self.effort, self.effort)


def excite(robot: Any, plant: Any, sensor: Any, reference: MultiSine, period: float,
           substeps: int, max_speed: float = 50.0) -> Recording:
    """Track ``reference`` on ``plant`` at the control period; record measured q and command.

    Args:
        robot: the controller's model (the tracking law's inverse dynamics).
        plant: a :class:`pvfc.sim.plant_base.PlantBase` (its truth may differ from ``robot``).
        sensor: the :class:`pvfc.sim.Encoder` whose readings are recorded.
        reference: the :class:`MultiSine`.
        period: control period T [s].
        substeps: plant integration steps per period.
        max_speed: a joint faster than this [rad/s] stops the run (``diverged``).
    """
    n = robot.n
    steps = int(round(reference.duration / period)) + 1
    t = np.arange(steps) * period
    qr, qdr, qddr = reference.at(t)
    law = TrackingLaw(robot, reference, period)
    plant.reset(qr[0], np.zeros(n), period, substeps)
    sensor.reset()
    q_meas = np.empty((steps, n))
    tau_rec = np.empty((steps, n))
    q_true = qr[0].copy()
    diverged = False
    for k in range(steps):
        z = sensor.read(q_true)
        q_meas[k] = z
        tau = law(z, qr[k], qdr[k], qddr[k], period)
        tau_rec[k] = tau
        q_true, qd_true = plant.advance(tau)
        if not (np.all(np.isfinite(qd_true)) and np.max(np.abs(qd_true)) <= max_speed):
            diverged = True
            steps = k + 1
            break
    return Recording(t[:steps], q_meas[:steps], tau_rec[:steps], float(period), qr[:steps],
                     diverged)
