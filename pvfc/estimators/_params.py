"""Shared pieces of the estimators: parameter specs, the measurement model, the circle.

* :class:`Param` -- one entry of an estimator's ``estimator.params`` (unit, default, range),
  so :func:`check_params` can validate a scenario's parameters per estimator type (unknown keys
  rejected with the valid ones) and ``pvfc estimators`` can list them.
* :class:`MeasurementModel` -- what the estimator may know about the position sensor: the
  encoder resolution Delta [rad] and the noise standard deviation sigma [rad]; the Kalman filter
  models quantization as measurement noise of variance Delta^2/12 (Belanger 1992), adaptive
  windowing uses Delta/2 as its uncertainty band.
* :func:`unwrap_onto` -- the increment of a wrapping (continuous-joint) encoder taken on the
  circle: every differencing estimator keeps an unwrapped copy of its last position and adds
  the measured increment wrapped into [-pi, pi).

Units: [rad] ([m] for prismatic joints), [s], [rad/s].
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pvfc._limits import short
from pvfc._paramcheck import check_mapping, finite_numbers
from pvfc.exceptions import ConfigError

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Param:
    """One parameter of an estimator (an entry of ``estimator.params``).

    Attributes:
        unit: SI unit shown by ``pvfc estimators`` ("" for dimensionless).
        default: the value used when the scenario does not set it (``None``: derived, see the
            description).
        description: one line.
        kind: ``"positive"`` (a finite number > 0, or a per-joint list of them), ``"int"``
            (an integer in ``choices``), ``"choice"`` (a string in ``choices``) or ``"bool"``.
        choices: the valid values of an ``"int"`` or ``"choice"`` parameter.
        nullable: ``None`` is a valid value (the derived default).
        maximum: the largest valid value of a ``"positive"`` parameter (beyond it the
            estimator's arithmetic overflows or its buffers outgrow memory).
    """

    unit: str
    default: Any
    description: str
    kind: str = "positive"
    choices: tuple[Any, ...] = ()
    nullable: bool = False
    maximum: float = math.inf

    def check(self, estimator: str, key: str, value: Any) -> Any:
        """Return ``value`` validated, or raise :class:`ConfigError` naming the key path."""
        where = f"estimator.params.{key}"
        if value is None:
            if self.nullable:
                return None
            raise ConfigError(f"{where}: estimator '{estimator}' needs a value ({self.unit})")
        if self.kind == "positive":
            value, vals = finite_numbers(value, lists=True, positive=True)
            if vals is None:
                raise ConfigError(
                    f"{where}: must be a finite number > 0 [{self.unit}] (or one per joint); "
                    f"got {short(value)}"
                )
            if any(v > self.maximum for v in vals):
                raise ConfigError(
                    f"{where}: must be at most {self.maximum:g} [{self.unit}]; got {short(value)}"
                )
            return vals if isinstance(value, list) else vals[0]
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: must be true or false; got {short(value)}")
            return value
        if value not in self.choices or isinstance(value, bool):
            valid = ", ".join(repr(c) for c in self.choices)
            raise ConfigError(f"{where}: must be one of {valid}; got {short(value)}")
        return value


def feedforward_param(default: bool = False) -> Param:
    """The ``feedforward`` parameter (:mod:`pvfc.estimators._feedforward`) with its default."""
    return Param("", default, "feed omega_d forward: differentiate q - sum(T omega_d) and add "
                 "omega_d (the paper filter's structure)", kind="bool")


def check_params(estimator: str, spec: Mapping[str, Param], params: Mapping[str, Any]
                 ) -> dict[str, Any]:
    """Validate a scenario's ``estimator.params`` against an estimator's parameter specs.

    Args:
        estimator: the estimator type (for messages).
        spec: its parameters, name -> :class:`Param`.
        params: the scenario's mapping.

    Returns:
        The validated parameters (only those given).

    Raises:
        ConfigError: an unknown key (the message lists the valid ones) or a bad value.
    """
    return check_mapping("estimator.params", "estimator", estimator, spec, params)


@dataclass(frozen=True)
class MeasurementModel:
    """What an estimator knows of the joint position sensor (:class:`pvfc.sim.Encoder`).

    Attributes:
        resolution: encoder resolution Delta per joint, shape (n,) [rad], or ``None`` (ideal).
        noise_std: additive Gaussian noise standard deviation sigma per joint, (n,) [rad].
    """

    resolution: np.ndarray | None
    noise_std: np.ndarray

    @classmethod
    def ideal(cls, n: int) -> MeasurementModel:
        """An ideal sensor: no quantization, no noise."""
        return cls(None, np.zeros(n))

    @classmethod
    def of_encoder(cls, encoder: Any, n: int) -> MeasurementModel:
        """The model of a :class:`pvfc.sim.Encoder` (its resolution and noise)."""
        res = getattr(encoder, "resolution", None)
        std = getattr(encoder, "noise_std", np.zeros(n))
        return cls(None if res is None else np.broadcast_to(res, (n,)).astype(float),
                   np.broadcast_to(np.asarray(std, dtype=float), (n,)).copy())

    def variance(self) -> np.ndarray:
        """Measurement noise variance Delta^2/12 + sigma^2 per joint, (n,) [rad^2]."""
        var = self.noise_std**2
        if self.resolution is not None:
            var = var + self.resolution**2 / 12.0
        return var

    def band(self) -> np.ndarray:
        """Uncertainty band of one reading, Delta/2 + 2 sigma per joint, (n,) [rad]."""
        b = 2.0 * self.noise_std
        if self.resolution is not None:
            b = b + 0.5 * self.resolution
        return b


def joint_vector(value: Any, n: int, key: str) -> np.ndarray:
    """A scalar or per-joint positive parameter as an (n,) array (ConfigError otherwise)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ConfigError(f"{key}: needs a number > 0 or {n} of them (one per joint); got "
                          f"{np.asarray(value).tolist()}")
    return arr


def wrap_angle(x: np.ndarray, out: np.ndarray) -> np.ndarray:
    """x wrapped into [-pi, pi) elementwise, written into ``out`` (no allocation) [rad]."""
    np.add(x, math.pi, out=out)
    np.remainder(out, TWO_PI, out=out)
    np.subtract(out, math.pi, out=out)
    return out


def unwrap_onto(q: np.ndarray, prev: np.ndarray,
                wrap: tuple[np.ndarray, np.ndarray] | None, out: np.ndarray,
                scratch: np.ndarray | None = None) -> np.ndarray:
    """The reading q unwrapped next to ``prev`` on the wrapping joints, into ``out``.

    For a continuous joint whose encoder wraps at 2 pi, ``out = prev + wrap(q - prev)``: the
    increment taken on the circle (valid while |qdot| T < pi). Other joints: ``out = q``.

    Args:
        q: the new reading, (n,) [rad].
        prev: the estimator's unwrapped previous position, (n,) [rad].
        wrap: ``(mask, ~mask)``, boolean (n,) arrays, mask True for the wrapping joints
            (:attr:`pvfc.estimators.Estimator.wrap`), or ``None`` (no wrapping).
        out: (n,) buffer for the result (may be ``prev`` itself).
        scratch: (n,) work buffer (default: a new array).
    """
    if wrap is None:
        np.copyto(out, q)
        return out
    d = np.empty_like(out) if scratch is None else scratch
    np.subtract(q, prev, out=d)
    wrap_angle(d, d)
    np.add(prev, d, out=out)
    np.copyto(out, q, where=wrap[1])
    return out


def fill_history(buf: np.ndarray, q: np.ndarray, slope: np.ndarray, T: float) -> None:
    """Fill a doubled ring buffer (2 W, n) with the past of a motion at ``slope`` ending at q.

    Slot i (and i + W) holds q - i T slope, the reading i samples back: the history agrees with
    the initial estimate vartheta_0 (a constant q for vartheta_0 = 0; the residual's ramp of
    slope -omega_d,0 with the feedforward).
    """
    W = buf.shape[0] // 2
    lag = -T * np.arange(W, dtype=float)[:, None]
    np.multiply(lag, slope[None, :], out=buf[:W])
    buf[:W] += q
    buf[W:] = buf[:W]
