r"""The velocity field base class, its region description and parameter checks.

A velocity field assigns a desired task velocity :math:`v(y)` to every task position :math:`y`
(Section 3.1 of the paper; the controller resolves it through (15) and needs
:math:`\partial v / \partial y` for the desired joint acceleration after (20)).

Two kinds of fields exist:

* ``"position"``: :math:`y \in R^m` holds positions [m] in the world frame of the robot base;
  ``dim == ny == m``.
* ``"pose"``: :math:`y = [p (3), R (9, row-major)]` (``ny = 12``) and the velocity is the
  twist :math:`(\dot p, \omega)` with the angular velocity in the world frame (``dim = 6``).

Every concrete field implements :meth:`Field.velocity`, :meth:`Field.jacobian`,
:meth:`Field.distance`, :meth:`Field.curve_points` and :meth:`Field.region`; the base class
builds the rest (input checks, sampling, description).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from pvfc.exceptions import (
    FieldError,
    FieldInputShapeError,
    FieldParameterError,
    NonFiniteFieldInputError,
)

__all__ = [
    "ContourField",
    "EvaluatedField",
    "Field",
    "FieldInputShapeError",
    "NonFiniteFieldInputError",
    "Region",
]


@dataclass(frozen=True)
class Region:
    """The intended region of use of a field (for tests, bounds and the tuning tool).

    The region is the axis-aligned box ``center +- half_widths`` in task position coordinates
    (world frame) minus a neighbourhood of the field's non-smooth or undefined set, which
    ``excluded`` names in words. Pose fields add a ball of rotations around the target.

    Attributes:
        center: centre of the box, shape (dim_pos,) [m].
        half_widths: half-widths of the box, shape (dim_pos,) [m].
        excluded: what :meth:`Field.sample` keeps away from, e.g. "the circle itself".
        max_angle: pose fields only: largest rotation angle from the target orientation that
            :meth:`Field.sample` draws [rad]; ``None`` for position fields.
    """

    center: np.ndarray
    half_widths: np.ndarray
    excluded: str = ""
    max_angle: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """Return the region as a JSON-ready mapping."""
        out: dict[str, Any] = {
            "center": [float(c) for c in self.center],
            "half_widths": [float(h) for h in self.half_widths],
            "excluded": self.excluded,
        }
        if self.max_angle is not None:
            out["max_angle"] = float(self.max_angle)
        return out

    def uniform(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """Draw ``k`` points uniformly in the box, shape (k, dim_pos) [m]."""
        u = rng.uniform(-1.0, 1.0, size=(k, len(self.center)))
        return self.center + u * self.half_widths


class Field(abc.ABC):
    """A desired velocity field :math:`v(y)` in task coordinates (Section 3.1, (13)-(15)).

    Subclasses set the attributes below in their constructor (through ``super().__init__``)
    and implement the abstract methods. Evaluation methods accept any array-like ``y`` of
    shape ``(ny,)`` and raise :class:`FieldInputShapeError` on a wrong shape,
    :class:`NonFiniteFieldInputError` on NaN/inf and
    :class:`~pvfc.exceptions.FieldDomainError` where the field is undefined.

    Attributes:
        type_name: the ``type`` under which the class is registered (the YAML ``type``).
        kind: ``"position"`` or ``"pose"``.
        dim: velocity dimension m (6 for a pose field).
        ny: length of the position vector y (== dim, 12 for a pose field).
        nominal_speed: speed on the desired curve [m/s] (0 for an attractor at its target).
        size: characteristic size of the desired curve (e.g. its radius) [m], used to scale
            tolerances.
    """

    type_name: ClassVar[str] = ""
    kind: ClassVar[str] = "position"

    def __init__(
        self,
        *,
        dim: int,
        nominal_speed: float,
        size: float,
        params: Mapping[str, Any],
        ny: int | None = None,
    ) -> None:
        self.dim = int(dim)
        self.ny = int(dim if ny is None else ny)
        self.nominal_speed = float(nominal_speed)
        self.size = float(size)
        self._params = dict(params)
        self._yshape = (self.ny,)

    # ---------------------------------------------------------------- abstract interface
    @abc.abstractmethod
    def velocity(self, y: Any) -> np.ndarray:
        """Desired task velocity v(y), shape (dim,) [m/s] (world frame).

        Args:
            y: task position, shape (ny,) [m] (pose fields: position then R row-major).
        """

    @abc.abstractmethod
    def jacobian(self, y: Any) -> np.ndarray:
        r"""Return the derivative of v along the task motion, shape (dim, dim) [1/s].

        ``dv/dt = jacobian(y) @ ydot`` where ydot is the task velocity: for position fields
        this is :math:`\partial v / \partial y`; for pose fields ydot = (pdot, omega) with the
        angular velocity omega in the world frame and R' = [omega]x R.

        Args:
            y: task position, shape (ny,) [m].
        """

    @abc.abstractmethod
    def distance(self, y: Any) -> float:
        """Distance from the position part of y to the desired curve [m] (target: attractor).

        Args:
            y: task position, shape (ny,) [m].
        """

    @abc.abstractmethod
    def curve_points(self, n: int = 256) -> np.ndarray:
        """Points on the desired curve in task coordinates, shape (n, dim_pos) [m].

        Args:
            n: number of points (an attractor returns its single target point).
        """

    @abc.abstractmethod
    def region(self) -> Region:
        """Return the field's intended region of use (see :class:`Region`)."""

    # ---------------------------------------------------------------- shared behaviour
    def velocity_and_jacobian(self, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(velocity(y), jacobian(y))``; fields override this to share work.

        Args:
            y: task position, shape (ny,) [m].

        Returns:
            v of shape (dim,) [m/s] and its Jacobian of shape (dim, dim) [1/s].
        """
        return self.velocity(y), self.jacobian(y)

    def admissible(self, y: np.ndarray) -> bool:
        """Whether y lies safely away from the non-smooth / undefined set.

        :meth:`sample` keeps only admissible points. The default accepts every point.

        Args:
            y: task position, shape (ny,) [m].
        """
        return True

    def sample(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """Draw ``k`` random task positions in the region, away from the non-smooth set.

        The default draws uniformly in the region's box and rejects points that are not
        :meth:`admissible`.

        Args:
            rng: the random generator (pass a seeded one for reproducible draws).
            k: number of points.

        Returns:
            Points of shape (k, ny) [m].

        Raises:
            FieldError: if the region is (nearly) empty of admissible points.
        """
        k = int(k)
        reg = self.region()
        out: list[np.ndarray] = []
        tries = 0
        while len(out) < k:
            tries += 1
            if tries > 200:
                raise FieldError(
                    f"field {self.label!r}: could not draw {k} admissible points in its "
                    f"region {reg.as_dict()} (got {len(out)})"
                )
            for p in reg.uniform(rng, max(2 * (k - len(out)), 16)):
                if self.admissible(p):
                    out.append(p)
                    if len(out) == k:
                        break
        return np.array(out, dtype=float).reshape(k, self.ny)

    @property
    def params(self) -> dict[str, Any]:
        """The resolved construction parameters (JSON-ready; ``make`` accepts them back)."""
        return _jsonable(self._params)

    def spec(self) -> dict[str, Any]:
        """Return a mapping that :func:`pvfc.fields.make` turns back into an equal field."""
        return {"type": self.type_name, **self.params}

    def describe(self) -> dict[str, Any]:
        """Return a JSON-ready description: type, kind, dimensions, speed, size, parameters."""
        return {
            "type": self.type_name,
            "kind": self.kind,
            "dim": self.dim,
            "ny": self.ny,
            "nominal_speed": self.nominal_speed,
            "size": self.size,
            "params": self.params,
            "region": self.region().as_dict(),
        }

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"{type(self).__name__}({args})"

    # ---------------------------------------------------------------- helpers for subclasses
    def _check_y(self, y: Any) -> np.ndarray:
        """Return y as a float array of shape (ny,), or raise a typed error."""
        if type(y) is not np.ndarray or y.dtype != np.float64:
            try:
                y = np.asarray(y, dtype=float)
            except (TypeError, ValueError) as exc:
                raise FieldInputShapeError(
                    f"field {self.label!r}: y must be a numeric array of shape "
                    f"({self.ny},), got {type(y).__name__}: {exc}"
                ) from None
        if y.shape != self._yshape:
            raise FieldInputShapeError(
                f"field {self.label!r}: y must have shape ({self.ny},) "
                f"({self._y_layout()}), got shape {y.shape}"
            )
        if not math.isfinite(sum(y.tolist())):  # NaN/inf propagate; ~5x cheaper than isfinite
            raise NonFiniteFieldInputError(
                f"field {self.label!r}: y must be finite, got {y.tolist()}"
            )
        return y

    @property
    def label(self) -> str:
        """The type name, or the class name for an unregistered field class."""
        return self.type_name or type(self).__name__

    def _y_layout(self) -> str:
        if self.kind == "pose":
            return "position [m] then rotation matrix row-major"
        return f"{self.dim}-D position [m]"


class EvaluatedField(Field):
    """A field whose velocity and Jacobian come from one private evaluation ``_eval``.

    Subclasses implement ``_eval(y, want_jac)`` returning ``(v, Jv)`` (``Jv`` may be ``None``
    when ``want_jac`` is False); velocity, jacobian and the hot path's velocity_and_jacobian
    then share that one evaluation. The subclass docstring names the field's non-smooth and
    undefined sets (where ``_eval`` raises :class:`~pvfc.exceptions.FieldDomainError`).
    """

    @abc.abstractmethod
    def _eval(self, y: Any, want_jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Return v(y) (dim,) [m/s] and, if asked, dv/dy (dim, dim) [1/s]."""

    def velocity(self, y: Any) -> np.ndarray:
        """Desired task velocity v(y), shape (dim,) [m/s] (world frame).

        Args:
            y: task position, shape (ny,) [m].

        Raises:
            FieldDomainError: where the field is undefined (see the class docstring).
        """
        return self._eval(y, False)[0]

    def jacobian(self, y: Any) -> np.ndarray:
        """Analytic dv/dy, shape (dim, dim) [1/s].

        Args:
            y: task position, shape (ny,) [m].
        """
        return self._eval(y, True)[1]  # type: ignore[return-value]

    def velocity_and_jacobian(self, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return v(y) [m/s] and dv/dy [1/s] from one evaluation.

        Args:
            y: task position, shape (ny,) [m].
        """
        return self._eval(y, True)  # type: ignore[return-value]


class ContourField(EvaluatedField):
    r"""Base of the contour-following fields: the shared speed profile (2-D, spline, 3-D).

    With the signed distance d to the curve (its first-order estimate for implicit curves),
    the unit normal n pointing away from the curve and the unit tangent t in the direction of
    travel, a contour field is

    .. math::

        v(y) = -A \tanh(d / W)\, n + B \exp(-(d / W_c)^2)\, t ,

    the paper's structure (convergence along the normal, circulation along the tangent that
    fades away from the curve) with smooth profiles. On the curve the speed is exactly B;
    the approach speed is always below A; near the curve the distance decays at rate A / W.

    A subclass stores its geometry, then calls ``super().__init__(**profile)``, which parses
    the profile and calls :meth:`_prepare` for the dimension and the size. The parameters the
    subclass wants reported by :attr:`params` go into ``self._shape_params`` first.

    Args:
        speed: speed on the curve B [m/s].
        approach_speed: bound A of the approach (normal) speed [m/s].
        width: distance scale W of the convergence, whose rate near the curve is A / W [m].
        circulation_width: distance scale W_c over which the circulation fades [m].
        direction: "ccw" (counter-clockwise about the interior, or about the plane normal
            for planar 3-D curves) or "cw".
    """

    def __init__(
        self,
        *,
        speed: float = 0.1,
        approach_speed: float = 0.1,
        width: float = 0.02,
        circulation_width: float = 0.1,
        direction: str = "ccw",
    ) -> None:
        t = self.label
        self._B = check_float(t, "speed", speed, unit="m/s", positive=True)
        self._A = check_float(t, "approach_speed", approach_speed, unit="m/s", positive=True)
        self._W = check_float(t, "width", width, unit="m", positive=True)
        self._Wc = check_float(t, "circulation_width", circulation_width, unit="m", positive=True)
        self._sigma = check_direction(t, "direction", direction)
        dim, size = self._prepare()
        super().__init__(
            dim=dim,
            nominal_speed=self._B,
            size=size,
            params={
                **getattr(self, "_shape_params", {}),
                "speed": self._B,
                "approach_speed": self._A,
                "width": self._W,
                "circulation_width": self._Wc,
                "direction": direction,
            },
        )

    @abc.abstractmethod
    def _prepare(self) -> tuple[int, float]:
        """Precompute the geometry; return (dim, size [m])."""

    def _profile(self, d: float) -> tuple[float, float, float, float]:
        """Return a = A tanh(d/W), da/dd, b = B exp(-(d/W_c)^2), db/dd for a signed d [m]."""
        th = math.tanh(d / self._W)
        q = d / self._Wc
        b = self._B * math.exp(-q * q)
        return self._A * th, self._A * (1.0 - th * th) / self._W, b, -2.0 * q / self._Wc * b


# ------------------------------------------------------------------------------------------
# parameter checks (used by the field constructors; messages name field type and parameter)
# ------------------------------------------------------------------------------------------
def _where(type_name: str, name: str) -> str:
    return f"field {type_name!r}, parameter {name!r}"


def check_float(
    type_name: str,
    name: str,
    value: Any,
    *,
    unit: str = "",
    positive: bool = False,
    nonnegative: bool = False,
    minimum: float | None = None,
) -> float:
    """Return ``value`` as a finite float or raise :class:`FieldParameterError`.

    Args:
        type_name: the field type, for the message.
        name: the parameter name, for the message.
        value: the value to check.
        unit: its unit, for the message (e.g. "m").
        positive: require value > 0.
        nonnegative: require value >= 0.
        minimum: require value >= minimum.
    """
    u = f" [{unit}]" if unit else ""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise FieldParameterError(f"{_where(type_name, name)} must be a number{u}, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise FieldParameterError(f"{_where(type_name, name)} must be finite{u}, got {x}")
    if positive and not x > 0.0:
        raise FieldParameterError(f"{_where(type_name, name)} must be > 0{u}, got {x}")
    if nonnegative and not x >= 0.0:
        raise FieldParameterError(f"{_where(type_name, name)} must be >= 0{u}, got {x}")
    if minimum is not None and not x >= minimum:
        raise FieldParameterError(f"{_where(type_name, name)} must be >= {minimum}{u}, got {x}")
    return x


def check_vector(
    type_name: str, name: str, value: Any, length: int | None, *, unit: str = ""
) -> np.ndarray:
    """Return ``value`` as a finite float vector (of ``length``) or raise FieldParameterError.

    Args:
        type_name: the field type, for the message.
        name: the parameter name, for the message.
        value: the value (a sequence of numbers).
        length: the required length, or ``None`` for any length >= 1.
        unit: its unit, for the message.
    """
    u = f" [{unit}]" if unit else ""
    want = f"a list of {length} numbers" if length is not None else "a list of numbers"
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise FieldParameterError(f"{_where(type_name, name)} must be {want}{u}, got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise FieldParameterError(
            f"{_where(type_name, name)} must be {want}{u}, got {value!r}"
        ) from None
    if arr.ndim != 1 or (length is not None and arr.shape[0] != length) or arr.size == 0:
        raise FieldParameterError(
            f"{_where(type_name, name)} must be {want}{u}, got {value!r} (shape {arr.shape})"
        )
    if not np.isfinite(arr).all():
        raise FieldParameterError(f"{_where(type_name, name)} must be finite{u}, got {value!r}")
    return arr


def check_direction(type_name: str, name: str, value: Any) -> float:
    """Return +1.0 for ``"ccw"`` and -1.0 for ``"cw"`` or raise FieldParameterError.

    Args:
        type_name: the field type, for the message.
        name: the parameter name, for the message.
        value: ``"ccw"`` (counter-clockwise, the paper's) or ``"cw"``.
    """
    if value == "ccw":
        return 1.0
    if value == "cw":
        return -1.0
    raise FieldParameterError(f"{_where(type_name, name)} must be 'ccw' or 'cw', got {value!r}")


def check_unit_vector(type_name: str, name: str, value: Any) -> np.ndarray:
    """Return a 3-vector normalised to unit length or raise FieldParameterError.

    The norm is ``math.hypot`` (plain double arithmetic, not NumPy's BLAS, whose kernels and
    so whose last bit depend on the CPU). A field stores the vector as given in its
    :meth:`Field.spec`, never this normalised copy (normalising a unit vector again can move
    it by 1 ulp), so ``make(f.spec())`` rebuilds ``f`` to the last bit (issue 24).

    Args:
        type_name: the field type, for the message.
        name: the parameter name, for the message.
        value: a non-zero 3-vector.
    """
    arr = check_vector(type_name, name, value, 3)
    nrm = math.hypot(*arr.tolist())
    if nrm < 1e-12:
        raise FieldParameterError(
            f"{_where(type_name, name)} must be a non-zero 3-vector, got {value!r}"
        )
    return arr / nrm


def _jsonable(value: Any) -> Any:
    """Convert numpy arrays / scalars and nested fields to plain Python values."""
    if isinstance(value, Field):
        return value.spec()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value
