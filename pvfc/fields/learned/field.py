r"""The learned point-to-point field ``type: learned``: a stable field fitted to demonstrations.

The fitted model (see :mod:`~pvfc.fields.learned.model`) lives in the demonstrations' frame
with the target at the origin. The field places it in the arm's workspace: 2-D tasks rotate
it by ``angle`` and scale it by ``scale`` about ``target``; 3-D tasks put the 2-D shape in the
plane through ``target`` with normal ``normal`` (in-plane axes from ``plane_basis(normal,
angle)``) and add a decay of the offset from that plane. With z the model-frame position,
s = ``scale``, k = ``speed_factor``, B the (d x 2) in-plane basis (B = R(angle) in 2-D) and
:math:`v_m` the model's field:

.. math::

    z = B^T (y - y^*) / s, \qquad
    v(y) = s\,k\,B\,v_m(z) - k_n\,(n^T (y - y^*))\,n, \qquad
    \partial v / \partial y = k\,B\,\partial v_m/\partial z\,B^T - k_n\,n n^T

(the last terms only in 3-D). Scaling positions and velocities by the same s keeps the
demonstrations' timing; k > 1 replays them faster.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any

import numpy as np

from pvfc.exceptions import FieldParameterError
from pvfc.fields._math import plane_basis, polyline_distance
from pvfc.fields.base import (
    EvaluatedField,
    Region,
    check_float,
    check_unit_vector,
    check_vector,
)
from pvfc.fields.learned.model import evaluator, load_model, model_eval
from pvfc.fields.registry import register

__all__ = ["LearnedField", "bundled_fit", "bundled_fits_dir"]


def bundled_fits_dir() -> Path:
    """The folder of the 30 shipped LASA fits (package data, ``<Shape>.npz``)."""
    return Path(__file__).resolve().parent / "lasa_fits"


def bundled_fit(name: str) -> Path:
    """Return the shipped fit of a LASA shape (case-insensitive name).

    Args:
        name: the LASA shape, e.g. ``"Angle"``.

    Raises:
        FieldParameterError: no shipped fit of that name (the message lists them).
    """
    files = {p.stem: p for p in sorted(bundled_fits_dir().glob("*.npz"))}
    lower = {k.lower(): k for k in files}
    if isinstance(name, str) and name.lower() in lower:
        return files[lower[name.lower()]]
    close = difflib.get_close_matches(str(name), list(files), n=2)
    hint = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
    raise FieldParameterError(
        f"field 'learned', parameter 'lasa': no fitted LASA shape {name!r}{hint}; shipped "
        f"shapes: {', '.join(files)}"
    )


@register("learned")
class LearnedField(EvaluatedField):
    """Stable point-to-point field learned from demonstrations (GMR + Lyapunov correction).

    Method: Gaussian mixture regression of velocity on position (SEDS's regression form,
    Khansari-Zadeh & Billard, IEEE T-RO 2011), made globally asymptotically stable at the
    target by construction with a quadratic control Lyapunov function and a C^1 minimal
    correction (after CLF-DM, Khansari-Zadeh & Billard, RAS 2014): V = z^T P z decreases as
    V' <= -c V everywhere (see :mod:`pvfc.fields.learned.clf`; c [1/s] is in the fitted
    file's metadata, in the model frame; times speed_factor in the world). ``stable: false``
    gives the unconstrained regression, the baseline, which does not stop at the target in
    general.

    Fitting is ``pvfc learn`` (or :func:`pvfc.fields.learned.model.fit`); a run only loads a
    fitted ``.npz``. ``distance`` is the distance to the target (the verdict's); the
    distance to the nearest demonstration is :meth:`demo_distance` (for plots).
    ``nominal_speed`` is the demonstrations' median speed (times scale and speed_factor);
    ``size`` the largest distance of a demonstration sample from the target.

    Non-smooth set: none away from the target (v is C^1); at the target v = 0 and v is
    Lipschitz (C^1 too when the fitted metadata's ``smooth_at_target`` is true).

    Args:
        lasa: name of a shipped LASA fit (e.g. "Angle"; see `pvfc learn --list`), or null.
        file: path of a fitted .npz (from `pvfc learn`), relative to the scenario's folder,
            or null; give exactly one of lasa and file.
        target: world position of the demonstrations' end point; 2 or 3 values [m].
        scale: world metres per demonstration metre (LASA shapes are ~0.05 m wide).
        angle: rotation of the shape about the plane's normal [rad].
        normal: plane normal for a 3-D target (world frame; ignored in 2-D).
        speed_factor: replay speed relative to the demonstrations (1 = as demonstrated).
        normal_gain: decay rate of the offset from the shape's plane (3-D only) [1/s].
        stable: true for the stabilised field, false for the unconstrained regression.
    """

    def __init__(
        self,
        lasa: str | None = None,
        file: str | None = None,
        target: Any = (0.26, -0.05),
        scale: float = 2.0,
        angle: float = 0.0,
        normal: Any = (1.0, 0.0, 0.0),
        speed_factor: float = 1.0,
        normal_gain: float = 5.0,
        stable: bool = True,
    ) -> None:
        t = "learned"
        if (lasa is None) == (file is None):
            raise FieldParameterError(
                f"field {t!r}: give exactly one of 'lasa' (a shipped LASA shape) and 'file' "
                f"(a fitted .npz from `pvfc learn`), got lasa={lasa!r}, file={file!r}"
            )
        if file is not None and not isinstance(file, str | Path):
            raise FieldParameterError(f"field {t!r}, parameter 'file' must be a path, got {file!r}")
        path = bundled_fit(lasa) if lasa is not None else Path(file)  # type: ignore[arg-type]
        model = load_model(path)
        self._target = check_vector(t, "target", target, None, unit="m")
        if len(self._target) not in (2, 3):
            raise FieldParameterError(
                f"field {t!r}, parameter 'target' must have 2 or 3 values [m], got "
                f"{len(self._target)}"
            )
        self._s = check_float(t, "scale", scale, positive=True)
        self._angle = check_float(t, "angle", angle, unit="rad")
        self._k = check_float(t, "speed_factor", speed_factor, positive=True)
        self._kn = check_float(t, "normal_gain", normal_gain, unit="1/s", positive=True)
        if not isinstance(stable, bool):
            raise FieldParameterError(f"field {t!r}, parameter 'stable' must be true or false")
        dim, dm = len(self._target), model.dim
        self._n = None
        if dm == 2 and dim == 2:
            c, s = math.cos(self._angle), math.sin(self._angle)
            self._B = np.array([[c, -s], [s, c]])
        elif dm == 2 and dim == 3:
            self._n = check_unit_vector(t, "normal", normal)
            e1, e2 = plane_basis(self._n, self._angle)
            self._B = np.column_stack([e1, e2])
        elif dm == 3 and dim == 3:
            self._B = np.eye(3)
        else:
            raise FieldParameterError(
                f"field {t!r}: a {dm}-D fitted model cannot be placed at a {dim}-D target "
                f"(give 'target' {dm} values)"
            )
        self._model = model
        self._ev = evaluator(model)
        self._stable = stable
        self._path = path
        params: dict[str, Any] = {
            "lasa": lasa, "file": None if file is None else str(file),
            "target": self._target.tolist(), "scale": self._s, "angle": self._angle,
            "normal": list(normal) if not isinstance(normal, np.ndarray) else normal.tolist(),
            "speed_factor": self._k, "normal_gain": self._kn, "stable": stable,
        }
        super().__init__(
            dim=dim,
            nominal_speed=model.median_speed * self._s * self._k,
            size=model.size() * self._s,
            params=params,
        )

    # ------------------------------------------------------------------ evaluation
    def evaluate_many(
        self, y: Any, want_jac: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Velocity and Jacobian at many points (vectorised).

        Args:
            y: task positions, shape (n, dim) [m] (world frame).
            want_jac: whether to compute the Jacobians.

        Returns:
            v of shape (n, dim) [m/s] and dv/dy of shape (n, dim, dim) [1/s] (None unless
            wanted).
        """
        Y = np.asarray(y, dtype=float).reshape(-1, self.dim)
        e = Y - self._target
        z = (e @ self._B) / self._s
        vm, jm = model_eval(z, self._ev, self._stable, want_jac)
        v = (self._s * self._k) * (vm @ self._B.T)
        if self._n is not None:
            w = e @ self._n
            v = v - self._kn * w[:, None] * self._n[None, :]
        if not want_jac:
            return v, None
        jac = self._k * np.einsum("ij,njk,lk->nil", self._B, jm, self._B)
        if self._n is not None:
            jac = jac - self._kn * np.outer(self._n, self._n)[None, :, :]
        return v, jac

    def velocity_many(self, y: Any) -> np.ndarray:
        """Velocity at many points, shape (n, dim) [m/s] (deprecated: ``evaluate_many``).

        Deprecated (issue 29: no code calls it); removed in the next version. Use
        ``evaluate_many(y, False)[0]``.

        Args:
            y: task positions, shape (n, dim) [m].
        """
        import warnings

        warnings.warn("LearnedField.velocity_many is deprecated and will be removed in the next "
                      "version; use evaluate_many(y, False)[0]", DeprecationWarning,
                      stacklevel=2)
        return self.evaluate_many(y, False)[0]

    def _eval(self, y: Any, want_jac: bool) -> tuple[np.ndarray, np.ndarray | None]:
        yy = self._check_y(y)
        v, jac = self.evaluate_many(yy[None, :], want_jac)
        return v[0], (None if jac is None else jac[0])

    # ------------------------------------------------------------------ geometry
    def distance(self, y: Any) -> float:
        """Distance to the target |y - y*| [m] (the verdict's convergence measure).

        Args:
            y: task position [m].
        """
        return float(np.linalg.norm(self._check_y(y) - self._target))

    def to_world(self, z: np.ndarray) -> np.ndarray:
        """Map model-frame points (n, d_model) [m] to world positions (n, dim) [m]."""
        return self._target + self._s * (np.asarray(z, dtype=float) @ self._B.T)

    def demonstrations(self) -> list[np.ndarray]:
        """The stored demonstration samples in the world frame, one (T_i, dim) array each [m]."""
        return [self.to_world(p) for p in self._model.demonstrations()]

    def demo_distance(self, y: Any) -> float:
        """Distance from y to the nearest demonstration (polyline through its samples) [m].

        Args:
            y: task position [m].
        """
        yy = self._check_y(y)
        return min(polyline_distance(p, yy, closed=False) for p in self.demonstrations())

    def curve_points(self, n: int = 256) -> np.ndarray:
        """Return the target as a single point, shape (1, dim) [m].

        Args:
            n: ignored (a point-to-point field's "curve" is its target).
        """
        return self._target[None, :].copy()

    def region(self) -> Region:
        """Return the demonstrations' bounding box enlarged by 50 % (world-axis box)."""
        z = self._model.demo_pos
        lo, hi = z.min(axis=0), z.max(axis=0)
        c, h = 0.5 * (lo + hi), 0.75 * (hi - lo)
        corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * len(c), indexing="ij"))
        corners = c + corners.reshape(len(c), -1).T * h
        w = self.to_world(corners)
        if self._n is not None:
            thick = 0.1 * self.size * self._n
            w = np.vstack([w + thick, w - thick])
        wlo, whi = w.min(axis=0), w.max(axis=0)
        return Region(
            center=0.5 * (wlo + whi),
            half_widths=np.maximum(0.5 * (whi - wlo), 1e-3 * self.size),
            excluded="nothing (C^1 away from the target; Lipschitz at it)",
        )

    @property
    def info(self) -> dict[str, Any]:
        """The fitted file's metadata (method, seed, c, diagnostics, versions)."""
        return self._model.info

    @property
    def model(self) -> Any:
        """The fitted :class:`~pvfc.fields.learned.model.LearnedModel` (model frame)."""
        return self._model
