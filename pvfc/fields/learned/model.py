"""A fitted learned field: the fit, the ``.npz`` file, and the evaluation in the model frame.

The model frame is the demonstrations' frame with the target at the origin, in metres.
:func:`fit` turns :class:`~pvfc.fields.learned.demos.Demonstrations` into a
:class:`LearnedModel` (a Gaussian mixture over position and velocity, see
:mod:`~pvfc.fields.learned.gmm`, and the quadratic Lyapunov function of
:mod:`~pvfc.fields.learned.clf`); :func:`save_model` / :func:`load_model` write and read it as
an ``.npz`` of plain arrays (``allow_pickle=False``, size caps, every array checked);
:func:`model_eval` evaluates the stable field (or the unconstrained regression) at many points.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pvfc._atomic import atomic_open
from pvfc.exceptions import DemonstrationError, FittedFieldFileError
from pvfc.fields.learned.clf import clf_eval, fit_quadratic_lyapunov
from pvfc.fields.learned.gmm import GMRParams, fit_gmm, gmr_eval, gmr_params, outlyingness

__all__ = [
    "FORMAT",
    "MAX_FILE_BYTES",
    "LearnedModel",
    "fit",
    "load_model",
    "model_eval",
    "save_model",
]

#: the format tag stored in every fitted file
FORMAT = "pvfc-learned-field-1"
#: largest fitted file read, on disk and uncompressed [bytes]
MAX_FILE_BYTES = 4 * 1024 * 1024
#: largest number of mixture components accepted from a file
MAX_COMPONENTS = 64
#: outlyingness beyond q_ref at which half of the extra off-data rate applies
Q0 = 2.0
#: demonstration samples kept per demonstration in the file (for plots and demo_distance)
KEEP_PER_DEMO = 100
#: the decrease rates tried by the automatic rule, as fractions of the demos' typical rate
RATE_GRID = (0.2, 0.1, 0.05, 0.02)
#: the fraction of demonstration samples that must already satisfy V' <= -c V
RATE_FRACTION = 0.9


class LearnedModel(NamedTuple):
    """A fitted field in the model frame (target at the origin; positions [m]).

    Attributes:
        priors: mixture weights, shape (K,).
        means: mixture means over (x, xdot), shape (K, 2d) [m, m/s].
        covs: mixture covariances, shape (K, 2d, 2d).
        P: Lyapunov matrix of V = x^T P x, shape (d, d), largest eigenvalue 1.
        c: guaranteed decrease V' <= -c V [1/s] (so V' <= -c lambda_min(P) |x|^2).
        c_far: extra decrease rate away from the data [1/s] (see ``clf.clf_eval``).
        q_ref: the outlyingness of the data (90th percentile over the demonstration samples).
        c_target: extra decrease rate near the target [1/s] (see ``clf.clf_eval``).
        ell_target: its length [m].
        ell: length over which the regression's velocity at the target is removed [m].
        demo_pos: kept demonstration samples, shape (M, d) [m] (relative to the target).
        demo_id: the demonstration of each kept sample, shape (M,) (int).
        demo_t: the time of each kept sample, shape (M,) [s].
        median_speed: the demonstrations' median speed [m/s].
        duration: the mean demonstration duration [s].
        meta: JSON text: name, source, seed, fit settings and diagnostics, versions.
    """

    priors: np.ndarray
    means: np.ndarray
    covs: np.ndarray
    P: np.ndarray
    c: float
    c_far: float
    q_ref: float
    c_target: float
    ell_target: float
    ell: float
    demo_pos: np.ndarray
    demo_id: np.ndarray
    demo_t: np.ndarray
    median_speed: float
    duration: float
    meta: str

    @property
    def dim(self) -> int:
        """Dimension d of the positions."""
        return int(self.P.shape[0])

    @property
    def info(self) -> dict[str, Any]:
        """The metadata as a mapping."""
        return json.loads(self.meta)

    def size(self) -> float:
        """Largest distance of a demonstration sample from the target [m]."""
        return float(np.max(np.linalg.norm(self.demo_pos, axis=1)))

    def demonstrations(self) -> list[np.ndarray]:
        """The kept demonstration samples, one (T_i, d) array per demonstration [m]."""
        return [self.demo_pos[self.demo_id == k] for k in np.unique(self.demo_id)]


class Evaluator(NamedTuple):
    """The derived arrays of a model, ready for :func:`model_eval`."""

    gmr: GMRParams
    f0: np.ndarray
    P: np.ndarray
    c: float
    c_far: float
    q_ref: float
    c_target: float
    ell_target: float
    ell: float


def evaluator(model: LearnedModel) -> Evaluator:
    """Derive the evaluation arrays of a model (inverse covariances, f(0))."""
    p = gmr_params(model.priors, model.means, model.covs)
    f0 = gmr_eval(np.zeros((1, model.dim)), p, want_jac=False)[0][0]
    return Evaluator(p, f0, model.P, float(model.c), float(model.c_far), float(model.q_ref),
                     float(model.c_target), float(model.ell_target), float(model.ell))


def model_eval(
    x: np.ndarray, ev: Evaluator, stable: bool = True, want_jac: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Evaluate the learned field at many points of the model frame.

    Args:
        x: positions relative to the target, shape (n, d) [m].
        ev: the model's evaluation arrays (:func:`evaluator`).
        stable: True for the stabilised field (:mod:`~pvfc.fields.learned.clf`), False for
            the unconstrained regression (the baseline).
        want_jac: whether to return dv/dx.

    Returns:
        v (n, d) [m/s] and dv/dx (n, d, d) [1/s] (None unless wanted).
    """
    if not stable:
        return gmr_eval(x, ev.gmr, want_jac)
    f, jf, q, dq = gmr_eval(x, ev.gmr, want_jac, want_q=True)
    return clf_eval(x, f, jf, ev.f0, ev.P, ev.c, ev.ell, ev.c_far, q, dq, q0=Q0, q_ref=ev.q_ref,
                    c_target=ev.c_target, ell_target=ev.ell_target)


# ------------------------------------------------------------------------------ fitting
def fit(
    demos: Any,
    *,
    n_components: int = 7,
    seed: int = 0,
    rate: float | None = None,
    far_rate: float = 1.0,
    target_rate: float = 0.5,
    stride: int = 2,
) -> LearnedModel:
    """Fit a learned field to demonstrations (deterministic for a given seed and versions).

    Steps: (1) a K-component Gaussian mixture over (x, xdot) by EM from a seeded k-means++
    start, on every ``stride``-th sample; (2) the quadratic Lyapunov matrix P that the
    demonstrations violate least (CLF-DM's criterion); (3) the decrease rate
    c = ``rate`` * median(|xdot| / |x|) over the samples farther than 10 % of the size from the
    target, and ell = 5 % of the size.

    The rate rule (``rate=None``, the default; computed from the demonstrations only, so
    deterministic): the largest fraction in :data:`RATE_GRID` whose c the demonstrations
    themselves satisfy (V' = 2 x^T P xdot <= -c x^T P x along them) on at least
    :data:`RATE_FRACTION` of their samples, else the smallest. Where the demonstrations move
    against V (much of Leaf_2, the bended lines, GShape), a large c only adds correction:
    the correction r(s, 2 rho) grows with rho = c V, so a weaker guaranteed rate bends the
    reproduction less (the off-data and near-target rates still make every start converge
    briskly). V' <= -c V with c > 0 holds whatever the choice.

    Args:
        demos: the :class:`~pvfc.fields.learned.demos.Demonstrations` (target at 0).
        n_components: number of Gaussians K.
        seed: seed of the mixture's initialisation.
        rate: c as a fraction of the demonstrations' typical rate |xdot| / |x|, or None for
            the rate rule above.
        far_rate: c_far as a fraction of the same typical rate.
        target_rate: c_target as a fraction of the demonstrations' median rate |xdot| / |x|
            within 2 ell_target of the target (ell_target = 5 % of the size).
        stride: use every stride-th sample for the mixture.

    Returns:
        The model (its ``meta`` records the settings, diagnostics and fitting time).

    Raises:
        DemonstrationError: too few samples for K components, or a bad setting.
    """
    import scipy  # lazy: only its version here

    if not (isinstance(n_components, int) and 1 <= n_components <= MAX_COMPONENTS):
        raise DemonstrationError(
            f"n_components must be an integer in [1, {MAX_COMPONENTS}], got {n_components!r}"
        )
    if not (isinstance(stride, int) and stride >= 1):
        raise DemonstrationError(f"stride must be an integer >= 1, got {stride!r}")
    if rate is not None and not (
        isinstance(rate, int | float) and math.isfinite(rate) and rate > 0
    ):
        raise DemonstrationError(f"rate must be a number > 0 (or None: the rule), got {rate!r}")
    x_all, v_all = demos.stacked()
    d = x_all.shape[1]
    data = np.hstack([np.vstack([p[::stride] for p in demos.pos]),
                      np.vstack([v[::stride] for v in demos.vel])])
    if data.shape[0] < 10 * n_components:
        raise DemonstrationError(
            f"{demos.name}: {data.shape[0]} samples are too few for {n_components} components "
            f"(at least {10 * n_components})"
        )
    priors, means, covs, diag = fit_gmm(data, n_components, seed)
    P, violation = fit_quadratic_lyapunov(x_all, v_all)
    r = np.linalg.norm(x_all, axis=1)
    size = float(r.max())
    far = r > 0.1 * size
    typical = float(np.median(np.linalg.norm(v_all[far], axis=1) / r[far]))
    rate_rule = rate is None
    if rate is None:
        vp = np.einsum("ni,ni->n", x_all, x_all @ P)  # V at the samples
        vdot = 2.0 * np.einsum("ni,ni->n", x_all @ P, v_all)  # V' along the demonstrations
        rate = RATE_GRID[-1]
        for frac in RATE_GRID:
            if float(np.mean(vdot <= -frac * typical * vp)) >= RATE_FRACTION:
                rate = frac
                break
    c = rate * typical
    c_far = far_rate * typical
    ell_target = 0.05 * size
    close = (r > 1e-9 * size) & (r < 2.0 * ell_target)
    c_target = target_rate * (
        float(np.median(np.linalg.norm(v_all[close], axis=1) / r[close])) if close.any()
        else typical
    )
    ell = 0.05 * size
    keep_pos, keep_id, keep_t = [], [], []
    for k, (p, t) in enumerate(zip(demos.pos, demos.t, strict=True)):
        idx = np.unique(np.linspace(0, len(p) - 1, KEEP_PER_DEMO).round().astype(int))
        keep_pos.append(p[idx])
        keep_id.append(np.full(len(idx), k, dtype=np.int64))
        keep_t.append(t[idx])
    q_ref = float(np.percentile(outlyingness(x_all, gmr_params(priors, means, covs))[0], 90))
    model = LearnedModel(
        priors, means, covs, P, float(c), float(c_far), q_ref, float(c_target),
        float(ell_target), float(ell),
        np.vstack(keep_pos), np.concatenate(keep_id), np.concatenate(keep_t),
        demos.median_speed(), demos.duration(), "{}",
    )
    ev = evaluator(model)
    # does the correction vanish near the target? (the base's linearisation decreases V at
    # a rate >= 2c): then the field is C^1 at the target too
    jb = gmr_eval(np.zeros((1, d)), ev.gmr)[1][0]
    sym = 0.5 * (P @ jb + jb.T @ P) + (c + c_target) * P
    meta = {
        "format": FORMAT,
        "name": demos.name,
        "dim": d,
        "method": "GMR (EM, k-means++ start) + quadratic CLF correction (CLF-DM, C^1)",
        "n_components": n_components,
        "seed": seed,
        "rate": rate,
        "rate_rule": (f"largest of {list(RATE_GRID)} met by {RATE_FRACTION:.0%} of the samples"
                      if rate_rule else "given"),
        "stride": stride,
        "c": c,
        "c_far": c_far,
        "q_ref": q_ref,
        "c_target": c_target,
        "ell_target": ell_target,
        "target_rate": target_rate,
        "far_rate": far_rate,
        "ell": ell,
        "lyapunov_violation": violation,
        "smooth_at_target": bool(np.max(np.linalg.eigvalsh(sym)) < 0.0),
        "log_likelihood": diag["log_likelihood"],
        "em_iterations": int(diag["iterations"]),
        "n_demos": len(demos.pos),
        "n_samples": int(x_all.shape[0]),
        "versions": {"numpy": np.__version__, "scipy": scipy.__version__},
    }
    return model._replace(meta=json.dumps(meta, sort_keys=True))


# ------------------------------------------------------------------------------ file I/O
_ARRAYS = ("priors", "means", "covs", "P", "demo_pos", "demo_id", "demo_t")
_SCALARS = ("c", "c_far", "q_ref", "c_target", "ell_target", "ell", "median_speed", "duration")


def model_path(path: str | os.PathLike[str]) -> Path:
    """The file :func:`save_model` writes for ``path``: ``.npz`` appended when missing."""
    out = Path(path)
    return out if out.suffix == ".npz" else out.with_name(out.name + ".npz")


def save_model(model: LearnedModel, path: str | os.PathLike[str]) -> Path:
    """Write a model as an ``.npz`` of plain arrays (no pickles); atomically.

    Args:
        model: the fitted model.
        path: the output file (``.npz`` is appended by NumPy if missing).

    Returns:
        The path written.
    """
    out = model_path(path)
    arrays: dict[str, np.ndarray] = {k: np.asarray(getattr(model, k)) for k in _ARRAYS}
    arrays.update({k: np.asarray(float(getattr(model, k))) for k in _SCALARS})
    arrays["meta"] = np.asarray(model.meta)
    with atomic_open(out, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return out


def _bad(path: Path, what: str) -> FittedFieldFileError:
    return FittedFieldFileError(f"fitted field file {path}: {what}")


def load_model(path: str | os.PathLike[str]) -> LearnedModel:
    """Read a fitted file safely: size caps, no pickles, every array's shape and values checked.

    Args:
        path: the ``.npz`` written by :func:`save_model` (or ``pvfc learn``).

    Raises:
        FittedFieldFileError: missing, above :data:`MAX_FILE_BYTES` (on disk or uncompressed),
            not an npz, holding object arrays, missing or malformed entries.
    """
    p = Path(path)
    if not p.is_file():
        raise _bad(p, "not found (make one with `pvfc learn ... --out FILE.npz`)")
    size = p.stat().st_size
    if size > MAX_FILE_BYTES:
        raise _bad(p, f"{size} bytes is above the limit of {MAX_FILE_BYTES}")
    try:
        with zipfile.ZipFile(p) as zf:
            total = sum(i.file_size for i in zf.infolist())
            names = {i.filename for i in zf.infolist()}
    except (zipfile.BadZipFile, OSError) as exc:
        raise _bad(p, f"not an .npz archive ({exc})") from None
    if total > MAX_FILE_BYTES:
        raise _bad(p, f"uncompressed size {total} bytes is above the limit of {MAX_FILE_BYTES}")
    need = set(_ARRAYS) | set(_SCALARS) | {"meta"}
    missing = sorted(k for k in need if f"{k}.npy" not in names)
    if missing:
        raise _bad(p, f"missing entries {', '.join(missing)} (not a pvfc fitted field)")
    try:
        with np.load(p, allow_pickle=False) as z:
            raw = {k: z[k] for k in need}
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise _bad(p, f"unreadable or holds pickled objects (refused): {exc}") from None
    try:
        meta = str(raw["meta"][()])
        info = json.loads(meta)
    except (ValueError, TypeError):
        raise _bad(p, "'meta' is not JSON text") from None
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise _bad(p, f"format tag is not {FORMAT!r}")
    for k in need - {"meta"}:
        if raw[k].dtype.kind not in "iuf":
            raise _bad(p, f"entry {k!r} must be numeric, got dtype {raw[k].dtype}")
        if not np.isfinite(raw[k]).all():
            raise _bad(p, f"entry {k!r} holds NaN or infinite values")
    priors = raw["priors"].astype(float)
    means = raw["means"].astype(float)
    covs = raw["covs"].astype(float)
    P = raw["P"].astype(float)
    K = priors.shape[0] if priors.ndim == 1 else -1
    if not 1 <= K <= MAX_COMPONENTS:
        raise _bad(p, f"'priors' must be a vector of 1..{MAX_COMPONENTS} weights")
    if P.ndim != 2 or P.shape[0] != P.shape[1] or P.shape[0] not in (2, 3):
        raise _bad(p, f"'P' must be 2 x 2 or 3 x 3, got shape {P.shape}")
    d = P.shape[0]
    if means.shape != (K, 2 * d) or covs.shape != (K, 2 * d, 2 * d):
        raise _bad(p, f"'means' / 'covs' must have shapes ({K}, {2 * d}) / ({K}, {2 * d}, "
                   f"{2 * d}), got {means.shape} / {covs.shape}")
    if np.any(priors <= 0) or abs(float(priors.sum()) - 1.0) > 1e-6:
        raise _bad(p, "'priors' must be positive and sum to 1")
    for name, mats in (("covs", covs), ("P", P[None])):
        if np.max(np.abs(mats - np.transpose(mats, (0, 2, 1)))) > 1e-9 * max(
            float(np.max(np.abs(mats))), 1e-300
        ):
            raise _bad(p, f"'{name}' must be symmetric")
        try:
            np.linalg.cholesky(mats)
        except np.linalg.LinAlgError:
            raise _bad(p, f"'{name}' must be positive definite") from None
    demo_pos = raw["demo_pos"].astype(float)
    demo_id = raw["demo_id"]
    demo_t = raw["demo_t"].astype(float)
    m = demo_pos.shape[0] if demo_pos.ndim == 2 else -1
    if m < 2 or demo_pos.shape[1] != d or demo_id.shape != (m,) or demo_t.shape != (m,):
        raise _bad(p, "'demo_pos' (M, d), 'demo_id' (M,) and 'demo_t' (M,) do not fit")
    scal = {k: float(raw[k]) if raw[k].shape == () else math.nan for k in _SCALARS}
    for k, val in scal.items():
        if not (val > 0 or (k in ("c_far", "q_ref", "c_target") and val >= 0)):
            raise _bad(p, f"'{k}' must be a positive number, got {raw[k]!r}")
    return LearnedModel(
        priors, means, covs, P, scal["c"], scal["c_far"], scal["q_ref"], scal["c_target"],
        scal["ell_target"], scal["ell"], demo_pos,
        demo_id.astype(np.int64), demo_t, scal["median_speed"], scal["duration"], meta,
    )
