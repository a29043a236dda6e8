"""User-defined fields from Python callables (``type: python``)."""

from __future__ import annotations

import difflib
import importlib
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from pvfc.exceptions import FieldError, UserFieldError
from pvfc.fields._math import CBRT_EPS, polyline_distance
from pvfc.fields.base import Field, Region, check_float, check_vector
from pvfc.fields.registry import register

__all__ = ["PythonField", "resolve_callable"]


def resolve_callable(spec: Any, what: str = "target") -> Callable[..., Any]:
    """Import ``"module:callable"`` (the attribute may be dotted, e.g. ``"pkg.mod:Cls.fn"``).

    Args:
        spec: the reference string.
        what: the parameter name, for messages.

    Returns:
        The callable.

    Raises:
        UserFieldError: no colon, empty parts, module not importable (or raising on import),
            attribute missing, or not callable.
    """
    where = f"field 'python', parameter {what!r}"
    if not isinstance(spec, str) or spec.count(":") != 1 or not all(spec.split(":")):
        raise UserFieldError(
            f"{where} must be a string 'module:callable' (e.g. "
            f"'pvfc.fields.examples:vortex'), got {spec!r}"
        )
    mod_name, attr = spec.split(":")
    try:
        obj: Any = importlib.import_module(mod_name)
    except ImportError as exc:
        raise UserFieldError(
            f"{where}: cannot import module {mod_name!r} of {spec!r} "
            f"({type(exc).__name__}: {exc}); is it on the Python path?"
        ) from exc
    except (Exception, SystemExit) as exc:  # the user's module failed while importing
        raise UserFieldError(
            f"{where}: importing module {mod_name!r} of {spec!r} raised {type(exc).__name__}: {exc}"
        ) from exc
    owner = mod_name
    for part in attr.split("."):
        if not hasattr(obj, part):
            names = [n for n in dir(obj) if not n.startswith("_")]
            close = difflib.get_close_matches(part, names, n=3)
            hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise UserFieldError(f"{where}: {owner!r} has no attribute {part!r} ({spec!r}){hint}")
        obj = getattr(obj, part)
        owner = f"{owner}.{part}"
    if not callable(obj):
        raise UserFieldError(f"{where}: {spec!r} is a {type(obj).__name__}, not a callable")
    return obj


@register("python")
class PythonField(Field):
    """A field given by Python callables: ``target: "module:callable"``.

    The callable is called as ``target(y, **params)`` with y of shape (dim,) [m] and returns
    v of shape (dim,) [m/s]. Its Jacobian is ``jacobian(y, **params)`` if given, otherwise
    central finite differences with the step h = cbrt(machine eps) * size (~6e-6 size):
    the error of a central difference is ~h^2 |v'''| / 6 + eps |v| / h, minimal for h of
    order cbrt(eps) times the length over which v changes, which ``size`` stands for (so
    the Jacobian is accurate to ~1e-10 relative for a field that varies on the scale
    ``size``). Outputs are checked on every call: a wrong shape, NaN/inf or an exception
    inside the callable raises :class:`~pvfc.exceptions.UserFieldError` (a
    :class:`~pvfc.exceptions.FieldError` raised by the callable passes through). The field
    is probed once when built, at center + half_width / 2 along (1, 1/2, 1/3, ...)
    normalised.

    Without ``distance`` or ``curve``, :meth:`distance` returns NaN (no desired curve is
    known); with ``curve`` only, it is the distance to the polyline of 4096 curve points.

    Args:
        target: "module:callable" returning v(y, **params), shape (dim,) [m/s].
        dim: task dimension m (y and v have this length).
        params: keyword arguments passed to every callable.
        jacobian: "module:callable" returning dv/dy (dim, dim) [1/s], or null for
            finite differences.
        distance: "module:callable" returning the distance to the desired curve [m], or null.
        curve: "module:callable" (n, **params) returning n curve points (n, dim) [m], or null.
        size: characteristic length of the field, scales the FD step [m].
        nominal_speed: speed on the desired curve [m/s].
        center: centre of the region of use (null: the origin) [m].
        half_width: half-width of the region's box (null: 2 size) [m].
    """

    def __init__(
        self,
        target: Any,
        dim: int = 2,
        params: Any = None,
        jacobian: Any = None,
        distance: Any = None,
        curve: Any = None,
        size: float = 0.1,
        nominal_speed: float = 0.1,
        center: Any = None,
        half_width: float | None = None,
    ) -> None:
        t = "python"
        if isinstance(dim, bool) or not isinstance(dim, int | np.integer) or dim < 1:
            raise UserFieldError(
                f"field {t!r}, parameter 'dim' must be an integer >= 1, got {dim!r}"
            )
        if params is None:
            params = {}
        if not isinstance(params, Mapping) or not all(isinstance(k, str) for k in params):
            raise UserFieldError(
                f"field {t!r}, parameter 'params' must be a mapping of keyword arguments, "
                f"got {params!r}"
            )
        self._kw = dict(params)
        self._fn = resolve_callable(target, "target")
        self._jac_fn = None if jacobian is None else resolve_callable(jacobian, "jacobian")
        self._dist_fn = None if distance is None else resolve_callable(distance, "distance")
        self._curve_fn = None if curve is None else resolve_callable(curve, "curve")
        sz = check_float(t, "size", size, unit="m", positive=True)
        self._h = CBRT_EPS * sz
        self._center = (
            np.zeros(int(dim)) if center is None else check_vector(t, "center", center, int(dim))
        )
        self._half = (
            2.0 * sz
            if half_width is None
            else check_float(t, "half_width", half_width, unit="m", positive=True)
        )
        self._refs = {"target": target, "jacobian": jacobian, "distance": distance, "curve": curve}
        super().__init__(
            dim=int(dim),
            nominal_speed=check_float(
                t, "nominal_speed", nominal_speed, unit="m/s", nonnegative=True
            ),
            size=sz,
            params={
                "target": target,
                "dim": int(dim),
                "params": self._kw,
                "jacobian": jacobian,
                "distance": distance,
                "curve": curve,
                "size": sz,
                "nominal_speed": float(nominal_speed),
                "center": None if center is None else self._center.tolist(),
                "half_width": half_width,
            },
        )
        self._polyline = None
        if self._curve_fn is not None:
            pts = self._call(self._curve_fn, "curve", 4096)
            pts = self._as_array(pts, "curve", None, "n = 4096")
            if pts.ndim != 2 or pts.shape[1] != self.dim:
                raise UserFieldError(
                    f"field 'python': curve {curve!r} must return points of shape (n, "
                    f"{self.dim}), got {pts.shape}"
                )
            self._polyline = pts
        u = 1.0 / np.arange(1, self.dim + 1)
        probe = self._center + 0.5 * self._half * u / np.linalg.norm(u)
        self.velocity(probe)
        if self._jac_fn is not None:
            self.jacobian(probe)

    # ------------------------------------------------------------------ calling user code
    def _call(self, fn: Callable[..., Any], what: str, arg: Any) -> Any:
        try:
            return fn(arg, **self._kw)
        except FieldError:
            raise
        except (Exception, SystemExit) as exc:  # sys.exit in a field is a failing field
            raise UserFieldError(
                f"field 'python': {what} {self._refs[what]!r} raised {type(exc).__name__}: {exc} "
                f"(called with {arg!r} and params {self._kw!r})"
            ) from exc

    def _as_array(self, out: Any, what: str, shape: tuple[int, ...] | None, at: str) -> np.ndarray:
        try:
            arr = np.asarray(out, dtype=float)
        except (TypeError, ValueError):
            raise UserFieldError(
                f"field 'python': {what} {self._refs[what]!r} returned {out!r} at {at}, not an "
                "array of numbers"
            ) from None
        if shape is not None and arr.shape != shape:
            raise UserFieldError(
                f"field 'python': {what} {self._refs[what]!r} must return shape {shape}, got "
                f"{arr.shape} at {at}"
            )
        if not np.isfinite(arr).all():
            raise UserFieldError(
                f"field 'python': {what} {self._refs[what]!r} returned non-finite values "
                f"{arr.tolist()} at {at}"
            )
        return arr

    # ------------------------------------------------------------------ interface
    def velocity(self, y: Any) -> np.ndarray:
        """v(y) from the user's callable, shape (dim,) [m/s].

        Args:
            y: task position [m].
        """
        y = self._check_y(y)
        return self._as_array(
            self._call(self._fn, "target", y.copy()), "target", (self.dim,), f"y = {y.tolist()}"
        )

    def jacobian(self, y: Any) -> np.ndarray:
        """dv/dy from the user's callable or central differences (h = cbrt(eps) size) [1/s].

        Args:
            y: task position [m].
        """
        y = self._check_y(y)
        if self._jac_fn is not None:
            return self._as_array(
                self._call(self._jac_fn, "jacobian", y.copy()),
                "jacobian",
                (self.dim, self.dim),
                f"y = {y.tolist()}",
            )
        jac = np.empty((self.dim, self.dim))
        h = self._h
        for j in range(self.dim):
            yp, ym = y.copy(), y.copy()
            yp[j] += h
            ym[j] -= h
            jac[:, j] = (self.velocity(yp) - self.velocity(ym)) / (2.0 * h)
        return jac

    def distance(self, y: Any) -> float:
        """Distance to the desired curve [m]: the user's, the polyline's, or NaN if unknown.

        Args:
            y: task position [m].
        """
        y = self._check_y(y)
        if self._dist_fn is not None:
            d = self._as_array(
                self._call(self._dist_fn, "distance", y.copy()), "distance", (), f"y = {y.tolist()}"
            )
            return float(d)
        if self._polyline is not None:
            return polyline_distance(self._polyline, y)
        return math.nan

    def curve_points(self, n: int = 256) -> np.ndarray:
        """Return the user's curve points, shape (n, dim) [m], or an empty (0, dim) array.

        Args:
            n: number of points.
        """
        if self._curve_fn is None:
            return np.zeros((0, self.dim))
        pts = self._as_array(
            self._call(self._curve_fn, "curve", int(n)), "curve", (int(n), self.dim), f"n = {n}"
        )
        return pts

    def region(self) -> Region:
        """Return the box center +- half_width."""
        return Region(
            center=self._center.copy(),
            half_widths=np.full(self.dim, self._half),
            excluded="nothing known (user field)",
        )
