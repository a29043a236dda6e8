"""The controllable-model check (``shared/DESIGN.md``): can the model-based law (19) use it.

The joint velocity loop (19) cancels M(q), C(q, w) and g(q) with the model, so the model must be
physically valid and M(q) invertible. One function, :func:`check_controllable`, used by the
loader, ``pvfc inspect`` and the sampling of mismatched plants.

After fixed joints are merged and the listed joints locked (Pinocchio's reduced model), every
*moving* body (the body of a joint of the reduced model, with its fixed children merged in)
must have

* a finite mass > 0 [kg],
* a finite, symmetric, positive-definite rotational inertia about its centre of mass
  [kg m^2] whose principal moments meet the triangle inequality I_a + I_b >= I_c within a
  relative tolerance,
* a finite centre of mass [m],

and M(q0) must be positive definite. Massless *fixed* frames (tool0, flanges) are fine: they are
merged into their moving parent and carry no dynamics of their own.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from pvfc.exceptions import UncontrollableModelError

__all__ = ["check_controllable", "TRIANGLE_RTOL", "MASS_MATRIX_RCOND"]

#: Relative tolerance of the triangle inequality on the principal moments (URDF files round
#: their inertias to a few digits, so a thin rod's I_a + I_b = I_c holds only to rounding).
TRIANGLE_RTOL = 1e-3
#: Smallest accepted ratio lambda_min / lambda_max of M(q0): below it, M is singular to the
#: precision of a double for the law's M^-1 (condition number above 1e12).
MASS_MATRIX_RCOND = 1e-12
#: how far outside its limits a joint may sit and still count as inside [rad or m] (rounding)
LIMIT_TOL = 1e-9


def first_outside(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> int | None:
    """The first joint of q (n,) outside [lower, upper] by more than :data:`LIMIT_TOL`, or None."""
    bad = np.flatnonzero((q < lower - LIMIT_TOL) | (q > upper + LIMIT_TOL))
    return int(bad[0]) if bad.size else None


def _body_problems(model: pin.Model) -> list[str]:
    problems: list[str] = []
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        name = model.names[j]
        mass = float(inertia.mass)
        com = np.asarray(inertia.lever, dtype=float)
        rot = np.asarray(inertia.inertia, dtype=float)
        where = f"body of joint {name!r}"
        if not np.isfinite(mass) or mass <= 0.0:
            problems.append(f"{where}: mass {mass:.6g} kg (must be finite and > 0)")
            continue
        if not np.all(np.isfinite(com)):
            problems.append(f"{where}: centre of mass {com.tolist()} m is not finite")
            continue
        if not np.all(np.isfinite(rot)):
            problems.append(f"{where}: inertia has non-finite entries")
            continue
        if np.max(np.abs(rot - rot.T)) > 1e-9 * max(1.0, np.max(np.abs(rot))):
            problems.append(f"{where}: inertia is not symmetric")
            continue
        ev = np.linalg.eigvalsh(rot)
        if ev[0] <= 0.0:
            problems.append(
                f"{where}: inertia about the centre of mass is not positive definite "
                f"(principal moments {', '.join(f'{e:.3g}' for e in ev)} kg m^2)"
            )
            continue
        if ev[0] + ev[1] < ev[2] * (1.0 - TRIANGLE_RTOL):
            problems.append(
                f"{where}: principal moments {', '.join(f'{e:.3g}' for e in ev)} kg m^2 "
                "break the triangle inequality I_a + I_b >= I_c (no physical body has them)"
            )
    return problems


def check_controllable(model: pin.Model, q0: np.ndarray | None = None, *, label: str = "robot"
                       ) -> None:
    """Raise :class:`~pvfc.exceptions.UncontrollableModelError` unless (19) can use ``model``.

    Args:
        model: the reduced Pinocchio model (fixed joints merged, listed joints locked).
        q0: a Pinocchio configuration (shape (model.nq,)) at which M must be positive definite;
            default the neutral configuration.
        label: the robot's name for the message.

    Raises:
        UncontrollableModelError: naming every offending body and why the law needs it.
    """
    problems = _body_problems(model)
    if problems:
        raise UncontrollableModelError(
            f"robot {label!r} has no controllable model: "
            + "; ".join(problems[:4])
            + (f"; and {len(problems) - 4} more" if len(problems) > 4 else "")
            + ". The model-based law (19) cancels M(q), C and g with the model, so every moving "
            "link needs a mass and a physical inertia: give each moving link an <inertial> with "
            "its mass, or lock the joint that moves it (robot.lock_joints)"
        )
    q = pin.neutral(model) if q0 is None else np.asarray(q0, dtype=float)
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    ev = np.linalg.eigvalsh(M)
    if not np.all(np.isfinite(ev)) or ev[0] <= MASS_MATRIX_RCOND * max(ev[-1], 0.0) or ev[0] <= 0:
        raise UncontrollableModelError(
            f"robot {label!r} has no controllable model: M(q0) is singular "
            f"(eigenvalues {ev[0]:.3g} .. {ev[-1]:.3g} kg m^2); the law (19) needs M positive "
            "definite -- a joint moves no mass (a point mass on its axis?)"
        )
