"""The estimator interface: the source of xi = omega_d - vartheta for the joint loop (19)-(20).

An estimator turns joint position measurements (and, for the ideal reference only, measured
velocities) into the velocity-error signal xi of (20). Every estimator works in two forms:

* **discrete** (a real controller at sample period T): :meth:`Estimator.reset` once, then
  :meth:`Estimator.update` once per sample with the new measurement;
* **continuous** (the paper's analysis and simulations): an ODE state ``s`` with
  :meth:`Estimator.initial_state`, :meth:`Estimator.xi` and :meth:`Estimator.derivative`, integrated
  together with the plant.

Units: joint positions in [rad] ([m] for prismatic joints), velocities in [rad/s], gains in [1/s],
times in [s].
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import numpy as np

from pvfc.estimators._feedforward import Feedforward
from pvfc.exceptions import InvalidGainError, NotResetError, ShapeError


def positive_gain(value: object, n: int, name: str) -> np.ndarray:
    """Return a per-joint positive gain vector (the diagonal of a diagonal gain matrix).

    Args:
        value: a scalar (same gain on every joint), a length-n sequence (the diagonal) or an
            n x n diagonal matrix.
        n: number of joints.
        name: the gain's name for the error message (e.g. ``"estimator.A"``).

    Returns:
        Array of shape (n,), every entry finite and > 0.

    Raises:
        InvalidGainError: wrong shape, non-diagonal matrix, non-finite or non-positive entries.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.ndim == 2:
        if arr.shape != (n, n) or np.count_nonzero(arr - np.diag(np.diag(arr))):
            raise InvalidGainError(
                f"{name} must be a scalar, a length-{n} diagonal or a diagonal {n}x{n} matrix; "
                f"got a {arr.shape[0]}x{arr.shape[1]} matrix"
                + ("" if arr.shape != (n, n) else " with off-diagonal entries")
            )
        arr = np.diag(arr).copy()
    elif arr.shape != (n,):
        raise InvalidGainError(
            f"{name} must be a scalar or have {n} entries (one per joint); got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise InvalidGainError(f"{name} must be finite and > 0 on every joint; got {arr.tolist()}")
    return arr


class Estimator(abc.ABC):
    """Base class of the velocity estimators (the source of xi in (19)-(20)).

    Attributes:
        name: the scenario's ``estimator.type``.
        n: number of joints.
        needs_velocity: True only for the ideal reference that reads measured joint velocities;
            every other estimator uses positions only.
        state_size: length of the continuous-time state (0 if the estimator is memoryless).
        capabilities: what the class declares (:mod:`pvfc.capabilities`): ``"continuous"``
            when it implements the continuous-time form (:meth:`initial_state`, :meth:`xi`,
            :meth:`derivative`), which ``simulation.mode: continuous`` needs; ``"kernel"`` when
            a compiled kernel (:mod:`pvfc.kernels`) evaluates the same as its update.
    """

    name: ClassVar[str] = ""
    needs_velocity: ClassVar[bool] = False
    capabilities: ClassVar[frozenset[str]] = frozenset()
    #: the compiled step (pvfc.kernels.step) that holds this estimator's state, if any: the
    #: state is handed back (``_kernel_import``) before the Python update runs again
    _kernel_owner: Any = None

    def _kernel_release(self) -> None:
        """Take the state back from a compiled step that ran this estimator's kernel."""
        owner = self._kernel_owner
        if owner is not None:
            self._kernel_owner = None
            owner.release_estimator(self)

    def __init__(self, n: int) -> None:
        if int(n) < 1:
            raise ShapeError(f"an estimator needs n >= 1 joints; got n = {n}")
        self.n = int(n)
        self._ready = False
        self.wrap: tuple[np.ndarray, np.ndarray] | None = None
        self._ff = None  # the omega_d feedforward (set_feedforward), None when off

    def set_continuous_joints(self, mask: np.ndarray | None) -> None:
        """Declare the joints whose encoder wraps at 2 pi (URDF ``continuous`` joints).

        Their increments are then taken on the circle, wrapped into [-pi, pi), by every
        differencing estimator and the filter (valid while |qdot| T < pi).

        Args:
            mask: boolean, shape (n,), True for a wrapping joint; ``None`` or all False: none.
        """
        if mask is None or not np.any(mask):
            self.wrap = None
            return
        m = np.asarray(mask, dtype=bool)
        if m.shape != (self.n,):
            raise ShapeError(f"continuous-joint mask must have shape ({self.n},); got {m.shape}")
        self.wrap = (m.copy(), ~m)

    @property
    def feedforward(self) -> bool:
        """True when the estimator differentiates the residual q - sum(T omega_d) (see below)."""
        return self._ff is not None

    def set_feedforward(self, on: bool) -> None:
        """Turn the omega_d feedforward on or off (``estimator.params.feedforward``).

        On: the estimator differentiates the residual r_k = q_k - sum_j T omega_d,j instead of q
        and returns vartheta = omega_d + (its estimate of r_dot), the structure of the paper's
        filter (23)-(24); see :mod:`pvfc.estimators._feedforward`. Takes effect at the next
        :meth:`reset`. Discrete form; an estimator with a continuous-time form implements it
        there itself.
        """
        if on:
            self._ff = Feedforward(self.n)
        else:
            self._ff = None
        self._ready = False

    # ----- discrete form ----------------------------------------------------------------
    @abc.abstractmethod
    def _reset(self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray) -> None:
        """Set the discrete state so that the estimate at t = 0 equals ``qdot0``."""

    @abc.abstractmethod
    def _update(
        self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None
    ) -> np.ndarray:
        """One sample of the discrete estimator; returns xi, shape (n,)."""

    def reset(
        self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray | None = None
    ) -> None:
        """Initialise the discrete estimator at the first sample.

        Args:
            q0: measured joint positions at t = 0, shape (n,) [rad].
            omega_d0: desired joint velocity (15) at q0, shape (n,) [rad/s].
            qdot0: the velocity estimate vartheta(0) to start from, shape (n,) [rad/s];
                default zeros (the robot assumed at rest).
        """
        qdot0 = np.zeros(self.n) if qdot0 is None else np.asarray(qdot0, dtype=float)
        self._kernel_owner = None  # a reset replaces any state a compiled step held
        q0, omega_d0 = np.asarray(q0, dtype=float), np.asarray(omega_d0, dtype=float)
        if self._ff is not None:  # the estimator of r = q - sum(T omega_d) starts at r_0 = q_0
            q0, qdot0 = self._ff.reset(q0, omega_d0, qdot0)
            omega_d0 = self._ff.zero
        self._reset(q0, omega_d0, qdot0)
        self._ready = True

    def update(
        self, q: np.ndarray, omega_d: np.ndarray, dt: float, qdot: np.ndarray | None = None
    ) -> np.ndarray:
        """Advance the estimator to the new sample and return xi = omega_d - vartheta (20).

        Args:
            q: measured joint positions at this sample, shape (n,) [rad].
            omega_d: desired joint velocity (15) at this sample, shape (n,) [rad/s].
            dt: time since the previous sample [s]; 0 on the first call after :meth:`reset`
                (as in libfranka's control callback).
            qdot: measured joint velocities [rad/s]; read only by estimators with
                ``needs_velocity`` (the ideal reference), ignored by all others.

        Returns:
            xi, shape (n,) [rad/s].

        Raises:
            NotResetError: :meth:`reset` was not called first.
        """
        if not self._ready:
            raise NotResetError(f"estimator '{self.name}': call reset(q0, omega_d0) before update")
        if self._kernel_owner is not None:
            self._kernel_release()
        if self._ff is not None:  # xi = omega_d - (omega_d + r_dot_hat) = -r_dot_hat
            return self._update(self._ff.residual(q, omega_d, dt, self.wrap), self._ff.zero, dt,
                                qdot)
        return self._update(q, omega_d, dt, qdot)

    # ----- continuous form --------------------------------------------------------------
    state_size: int = 0

    def initial_state(
        self, q0: np.ndarray, omega_d0: np.ndarray, qdot0: np.ndarray | None = None
    ) -> np.ndarray:
        """Continuous-time state at t = 0 giving the estimate vartheta(0) = qdot0 (default 0).

        Returns:
            State vector, shape (state_size,).
        """
        return np.zeros(0)

    def xi(self, s: np.ndarray, q: np.ndarray, omega_d: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Continuous-time output xi = omega_d - vartheta for state s at positions q.

        ``qdot`` (the true velocity) is read only by estimators with ``needs_velocity``. Only
        estimators that declare the ``"continuous"`` capability implement it; the runner
        refuses ``simulation.mode: continuous`` for the others before a run starts.
        """
        raise NotImplementedError(f"estimator '{self.name}' has no continuous-time form")

    def derivative(
        self, s: np.ndarray, q: np.ndarray, omega_d: np.ndarray, xi: np.ndarray
    ) -> np.ndarray:
        """Continuous-time state derivative ds/dt, shape (state_size,)."""
        return np.zeros(0)
