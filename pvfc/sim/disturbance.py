"""Process forces: a wrench at the end effector (a tool in contact: cutting, deburring).

``plant.disturbance`` gives a force f [N] and a moment m [N m] at the end-effector frame's
origin, both in world axes: ``constant`` (f, m), ``sinusoidal`` (f, m) sin(2 pi frequency t),
or ``random``: a first-order Gauss-Markov process per component with standard deviation (f, m)
and the given bandwidth [Hz], sampled at the control period from ``default_rng(seed)``:
w_{k+1} = a w_k + sqrt(1 - a^2) sigma e_k, a = exp(-2 pi bandwidth T), w_0 ~ N(0, sigma^2).

The plant adds the joint torque J(q)^T w with J the frame's 6 x n LOCAL_WORLD_ALIGNED Jacobian
(linear rows, then angular), evaluated at the start of each control period and held over it, as
the commanded torque is: the same on every engine.
"""

from __future__ import annotations

import math

import numpy as np

from pvfc.exceptions import ConfigError

KINDS = ("none", "constant", "sinusoidal", "random")


class Disturbance:
    """An end-effector wrench in the world frame, as joint torques of the plant's model.

    Args:
        robot: the plant's robot (its end-effector frame and model).
        kind: ``constant``, ``sinusoidal`` or ``random``.
        force: force (3,) [N] (amplitude / standard deviation).
        torque: moment (3,) [N m] (as force).
        frequency: sinusoid frequency [Hz].
        bandwidth: random process bandwidth [Hz].
        seed: random seed.
    """

    def __init__(self, robot, kind: str, force, torque=(0.0, 0.0, 0.0), frequency: float = 1.0,
                 bandwidth: float = 5.0, seed: int = 0) -> None:
        if kind not in KINDS[1:]:
            raise ConfigError(f"plant.disturbance.type: unknown {kind!r}; valid: "
                              + ", ".join(map(repr, KINDS)))
        w = np.concatenate([np.asarray(force, float).reshape(-1), np.asarray(torque, float)
                            .reshape(-1)])
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ConfigError("plant.disturbance.force / torque: 3 finite values each [N], "
                              f"[N m]; got {w.tolist()}")
        self.robot = robot
        self.kind = kind
        self.amplitude = w
        self.frequency = float(frequency)
        self.bandwidth = float(bandwidth)
        self.seed = int(seed)
        self._data = robot.model.createData()
        self.reset(1e-3)

    def reset(self, period: float) -> None:
        """Restart the process for control period ``period`` [s]."""
        self._T = float(period)
        self._rng = np.random.default_rng(self.seed)
        self._a = math.exp(-2.0 * math.pi * self.bandwidth * self._T)
        self._w = self.amplitude * self._rng.standard_normal(6)
        self._k = -1

    def wrench(self, t: float) -> np.ndarray:
        """The wrench (6,) [N, N m] (force then moment, world axes) at time t [s].

        The random process advances one step per control period; call with increasing t.
        """
        if self.kind == "constant":
            return self.amplitude
        if self.kind == "sinusoidal":
            return self.amplitude * math.sin(2.0 * math.pi * self.frequency * t)
        k = int(round(t / self._T))
        while self._k < k:
            if self._k >= 0:
                a = self._a
                self._w = a * self._w + math.sqrt(1.0 - a * a) * self.amplitude \
                    * self._rng.standard_normal(6)
            self._k += 1
        return self._w

    def joint_torque(self, t: float, q: np.ndarray) -> np.ndarray:
        """J(q)^T w(t) (n,) [N m] at joint angles q [rad]."""
        import pinocchio as pin

        r = self.robot
        J = pin.computeFrameJacobian(r.model, self._data, r._cmap.to_config(q), r.ee_frame_id,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).reshape(6, r.n)
        return J.T @ self.wrench(t)
