"""Composition of fields: ``type: sum`` and ``type: scale``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pvfc.capabilities import KERNEL
from pvfc.exceptions import FieldParameterError
from pvfc.fields.base import Field, Region, check_float
from pvfc.fields.registry import make, register
from pvfc.kernels.programs import field_leaves, shifted

__all__ = ["ScaleField", "SumField"]


def _nested(t: str, name: str, spec: Any) -> Field:
    if not isinstance(spec, Mapping | Field):
        raise FieldParameterError(
            f"field {t!r}, parameter {name!r} must be a field mapping with a 'type', got {spec!r}"
        )
    return make(spec)


@register("sum")
class SumField(Field):
    """Sum of fields of the same kind and dimension: v = sum_i v_i, J = sum_i J_i.

    The geometry (distance, curve, region, size, nominal speed) is the first field's: the
    first term is the primary task, the others shape the flow. Non-smooth / undefined sets:
    the union of the terms'.

    Args:
        fields: list of field mappings (at least one), all with the same kind and dim.
    """

    capabilities = frozenset({KERNEL})

    def __init__(self, fields: Any) -> None:
        t = "sum"
        if isinstance(fields, Mapping | str) or not isinstance(fields, Sequence) or not fields:
            raise FieldParameterError(
                f"field {t!r}, parameter 'fields' must be a non-empty list of field mappings, "
                f"got {fields!r}"
            )
        terms = [_nested(t, f"fields[{i}]", f) for i, f in enumerate(fields)]
        first = terms[0]
        for i, f in enumerate(terms[1:], start=1):
            if (f.kind, f.dim, f.ny) != (first.kind, first.dim, first.ny):
                raise FieldParameterError(
                    f"field {t!r}: fields[{i}] ({f.type_name!r}, kind {f.kind}, dim {f.dim}) "
                    f"does not match fields[0] ({first.type_name!r}, kind {first.kind}, dim "
                    f"{first.dim}); all terms need the same kind and dimension"
                )
        self._terms = terms
        self.kind = first.kind  # type: ignore[misc]
        super().__init__(
            dim=first.dim,
            ny=first.ny,
            nominal_speed=first.nominal_speed,
            size=first.size,
            params={"fields": terms},
        )

    @property
    def terms(self) -> list[Field]:
        """The summed fields."""
        return list(self._terms)

    def velocity(self, y: Any) -> np.ndarray:
        """Sum of the terms' velocities, shape (dim,) [m/s].

        Args:
            y: task position, shape (ny,) [m].
        """
        y = self._check_y(y)
        return np.sum([f.velocity(y) for f in self._terms], axis=0)

    def jacobian(self, y: Any) -> np.ndarray:
        """Sum of the terms' Jacobians, shape (dim, dim) [1/s].

        Args:
            y: task position, shape (ny,) [m].
        """
        return self.velocity_and_jacobian(y)[1]

    def velocity_and_jacobian(self, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return the summed velocity and Jacobian.

        Args:
            y: task position, shape (ny,) [m].
        """
        y = self._check_y(y)
        v, jac = self._terms[0].velocity_and_jacobian(y)
        v, jac = v.copy(), jac.copy()
        for f in self._terms[1:]:
            vi, ji = f.velocity_and_jacobian(y)
            v += vi
            jac += ji
        return v, jac

    def _kernel_leaves(self):
        """The terms' leaves, concatenated (None if one term has no kernel)."""
        out = []
        for term in self._terms:
            leaves = field_leaves(term)
            if leaves is None:
                return None
            out.extend(leaves)
        return out

    def distance(self, y: Any) -> float:
        """Return the first field's distance [m].

        Args:
            y: task position, shape (ny,) [m].
        """
        return self._terms[0].distance(y)

    def curve_points(self, n: int = 256) -> np.ndarray:
        """Return the first field's curve points [m].

        Args:
            n: number of points.
        """
        return self._terms[0].curve_points(n)

    def region(self) -> Region:
        """Return the first field's region."""
        return self._terms[0].region()

    def admissible(self, y: np.ndarray) -> bool:
        """Whether y is admissible for every term.

        Args:
            y: task position, shape (ny,) [m].
        """
        return all(f.admissible(y) for f in self._terms)

    def sample(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """Draw samples of the first field that every other term admits, shape (k, ny).

        Args:
            rng: the random generator.
            k: number of points.
        """
        out: list[np.ndarray] = []
        for _ in range(100):
            for p in self._terms[0].sample(rng, max(k, 16)):
                if all(f.admissible(p) for f in self._terms[1:]):
                    out.append(p)
                    if len(out) == k:
                        return np.array(out)
        raise FieldParameterError(
            "field 'sum': could not draw points admissible for every term in the first "
            "term's region"
        )


@register("scale")
class ScaleField(Field):
    """A field times a positive factor: v = factor * v_inner (same geometry).

    Args:
        field: the inner field mapping.
        factor: the positive factor (dimensionless).
    """

    capabilities = frozenset({KERNEL})

    def __init__(self, field: Any, factor: float = 1.0) -> None:
        t = "scale"
        inner = _nested(t, "field", field)
        self._k = check_float(t, "factor", factor, positive=True)
        self._inner = inner
        self.kind = inner.kind  # type: ignore[misc]
        super().__init__(
            dim=inner.dim,
            ny=inner.ny,
            nominal_speed=self._k * inner.nominal_speed,
            size=inner.size,
            params={"field": inner, "factor": self._k},
        )

    @property
    def inner(self) -> Field:
        """The scaled field."""
        return self._inner

    def velocity(self, y: Any) -> np.ndarray:
        """Return factor * v_inner(y) [m/s].

        Args:
            y: task position, shape (ny,) [m].
        """
        return self._k * self._inner.velocity(y)

    def jacobian(self, y: Any) -> np.ndarray:
        """Return factor * J_inner(y) [1/s].

        Args:
            y: task position, shape (ny,) [m].
        """
        return self._k * self._inner.jacobian(y)

    def velocity_and_jacobian(self, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return the scaled velocity and Jacobian.

        Args:
            y: task position, shape (ny,) [m].
        """
        v, jac = self._inner.velocity_and_jacobian(y)
        return self._k * v, self._k * jac

    def _kernel_leaves(self):
        """The inner field's leaves with their weights times the factor."""
        leaves = field_leaves(self._inner)
        return None if leaves is None else shifted(leaves, weight=self._k)

    def distance(self, y: Any) -> float:
        """Return the inner field's distance [m].

        Args:
            y: task position, shape (ny,) [m].
        """
        return self._inner.distance(y)

    def curve_points(self, n: int = 256) -> np.ndarray:
        """Return the inner field's curve points [m].

        Args:
            n: number of points.
        """
        return self._inner.curve_points(n)

    def region(self) -> Region:
        """Return the inner field's region."""
        return self._inner.region()

    def admissible(self, y: np.ndarray) -> bool:
        """Return the inner field's admissibility.

        Args:
            y: task position, shape (ny,) [m].
        """
        return self._inner.admissible(y)

    def sample(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """Draw the inner field's samples.

        Args:
            rng: the random generator.
            k: number of points.
        """
        return self._inner.sample(rng, k)
