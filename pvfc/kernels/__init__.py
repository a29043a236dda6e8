"""Compiled (Numba) kernels of the control step: one switch, one cache, plug-in points.

The controller's readable NumPy code (:mod:`pvfc.controller`, :mod:`pvfc.dls`, the fields and
the estimators) is the reference; this package holds the same formulas as a few fused,
compiled kernels that the step calls once each, between its Pinocchio calls:

1. ``resolve`` -- task rows of J, y = h(q), the field's v and dv/dy (compiled field program),
   the damped inverse Gram matrix, omega_d = J^+ v and the posture term (15);
2. ``accelerate`` -- the estimator's update (xi, (20)) and the desired acceleration omega_d*';
3. ``torque`` -- K_v tanh(xi) + (RNEA) + F_v omega_d + F_c tanh(omega_d / eps), saturation
   and the finiteness check (19).

Pinocchio's calls stay as they are (:class:`pvfc.kernels.step.CompiledStep`). The step calls
the kernels through their compiled entry points (:func:`entry`: the argument types are fixed
when the step is built). The sampled simulation's period runs fused with the plant's RK4 stages
(:mod:`pvfc.kernels.plant`) in :mod:`pvfc.kernels.period`.

Kernels are pure functions over C-contiguous float64 (and int64) arrays, ``numba.njit(cache=
True)``, with no Python object inside. A kernel that meets a case it does not handle (a field's
undefined set, a singular Jacobian without damping) returns a status code instead of raising,
and the Python side re-runs the reference code, which raises the typed error with its message.

**Switch.** ``PVFC_NO_JIT=1`` (any non-empty value other than ``0``) selects the NumPy reference
everywhere: the controller never imports numba. :func:`jit_enabled` answers it.

**Cache.** Compiled code is cached on disk in :func:`cache_dir`: ``NUMBA_CACHE_DIR`` if the user
set it, else ``<virtual environment>/var/cache/pvfc-numba`` when Python runs in a writable
virtual environment, else the user's cache folder (``$XDG_CACHE_HOME`` or ``~/.cache``)
``/pvfc/numba``; never the working tree (numba's default would be the ``__pycache__`` beside
the sources). numba keeps the code in a subfolder per version of the kernels' sources
(:func:`kernel_cache_dir`, ``src-<digest>``): it checks a cached function against its own file
only, so a kernel calling one from another module would otherwise keep a stale callee after
an upgrade. The first run on a fresh install compiles (see ``benchmarks/bench_coldstart.py``
for the measured cost); later runs load the cache.

**Which objects get a kernel** is decided by declared capability (:mod:`pvfc.capabilities`,
name ``kernel``): :func:`pvfc.kernels.programs.field_program` and
:func:`pvfc.kernels.programs.estimator_program` return a program only when the class declares
``kernel`` and no subclass below the declaring class overrides one of the evaluations the
kernel stands for. Everything else (user fields, ``type: python``, the measured-velocity
reference, a subclass with its own ``_local``) runs its Python methods inside the compiled step.

How to plug in
--------------
*A field family.* Add a leaf code and a leaf function ``_leaf_<name>(par, p, y, yo, v, Jv, vo,
w)`` in :mod:`pvfc.kernels._fieldk` (add ``w`` times the field's v and dv/dy at the task slice
``y[yo:]`` into ``v[vo:]`` and ``Jv[vo:, vo:]``; return 0, or a non-zero status where the field
is undefined; temporaries go in the scratch ``sc`` of ``SCRATCH`` floats that ``field_eval``
passes, not in fresh arrays), dispatch it in ``field_eval``, declare
``capabilities = frozenset({"kernel"})`` in the field class and give it
``_kernel_leaves(self)`` returning :class:`pvfc.kernels.programs.Leaf` rows (code,
parameters) and ``_kernel_evaluations`` (the private methods the kernel stands for). The
equivalence test (``tests/test_kernels.py``) then needs a sample spec of the type.

*An estimator.* Add a code in :mod:`pvfc.kernels.programs` (``EST_*``), its update in
``_estimator_update`` of :mod:`pvfc.kernels._lawk` (reads ``params``, updates ``state`` in
place, writes xi), and in the estimator class ``capabilities`` with ``kernel``,
``_kernel_export(self) -> (code, params, state)`` and ``_kernel_import(self, state)`` (the
state round trip, so the Python object and the kernel can hand the state over at any sample).

*A velocity scaling stage (joint velocity limits).* ``resolve`` ends with the hook
``_velocity_scale`` and ``accelerate`` with its derivative: a limit computes s(q) in (0, 1] and
its gradient, the kernel scales omega_d by s and adds (ds/dt) omega_d to omega_d*' (ds/dt =
grad s . omega_d). The stage is selected by ``ctx_i[I_LIMIT]`` (0: none) with its parameters in
the float context; see the comments at the hook.
"""

from __future__ import annotations

from typing import Any

from pvfc.kernels._numba import (
    NO_JIT_ENV,
    cache_dir,
    entry,
    jit_enabled,
    kernel_cache_dir,
    numba_module,
)

__all__ = ["NO_JIT_ENV", "cache_dir", "compiled_step", "entry", "field_kernel", "fused_loop",
           "jit_enabled", "kernel_cache_dir", "numba_module", "plant_rk4"]


def compiled_step(ctrl: Any, output_type: type) -> Any:
    """The compiled step of a (reset) controller, or None for the NumPy reference path.

    None when ``PVFC_NO_JIT`` is set or the controller's options have no compiled form
    (:func:`pvfc.kernels.step.compiled_step`). Imports numba (and loads or compiles the
    kernels) on first use.
    """
    if not jit_enabled():
        return None
    from pvfc.kernels.step import compiled_step as make

    return make(ctrl, output_type)


def field_kernel(field: Any) -> Any:
    """A callable ``y -> (v, dv/dy)`` on the field's compiled program, or None.

    None when the field has no kernel (by declared capability) or ``PVFC_NO_JIT`` is set. The
    callable does not check y (shape (ny,), finite) and raises
    :class:`~pvfc.exceptions.FieldDomainError` through the field's own method where the
    kernel reports the field undefined. For tests and batch evaluation; the controller calls
    the program inside its fused kernel.
    """
    if not jit_enabled():
        return None
    from pvfc.kernels.programs import field_program

    program = field_program(field)
    if program is None:
        return None
    import numpy as np

    from pvfc.kernels._fieldk import SCRATCH, field_eval

    prog, par, m = program.prog, program.par, int(field.dim)

    def evaluate(y: Any) -> tuple[Any, Any]:
        y = np.ascontiguousarray(y, dtype=np.float64)
        v, jac = np.empty(m), np.empty((m, m))
        if field_eval(prog, par, y, v, jac, np.empty(SCRATCH)) != 0:
            return field.velocity_and_jacobian(y)
        return v, jac

    return evaluate


def fused_loop(controller: Any, plant: Any, sensor: Any, log_every: int) -> Any:
    """The fused sampled period (:class:`pvfc.kernels.period.FusedLoop`), or None.

    None when ``PVFC_NO_JIT`` is set or a part has no kernel form
    (:func:`pvfc.kernels.period.fused_loop`): the simulation then runs its general loop.
    """
    if not jit_enabled() or getattr(controller, "_compiled", None) is None:
        return None
    from pvfc.kernels.period import fused_loop as make

    return make(controller, plant, sensor, log_every)


def plant_rk4(plant: Any) -> Any:
    """The plant's compiled RK4 (:class:`pvfc.kernels.plant.CompiledRK4`), or None (no JIT).

    Built on its first call, so a plant that never steps (continuous mode) imports no numba.
    None also when the plant's class does not declare ``kernel`` or a subclass overrides
    ``acceleration`` without declaring it again (:func:`pvfc.capabilities.fast_entry`): the
    compiled stages would bypass the override.
    """
    if not jit_enabled():
        return None
    from pvfc.capabilities import KERNEL, fast_entry

    if fast_entry(plant, KERNEL, "rk4", ("acceleration",)) is None:
        return None
    return _LazyRK4(plant)


class _LazyRK4:
    """Builds the :class:`~pvfc.kernels.plant.CompiledRK4` of a plant on first use."""

    def __init__(self, plant: Any) -> None:
        self._plant = plant
        self._impl: Any = None

    def __call__(self, *args: Any) -> Any:
        impl = self._impl
        if impl is None:
            from pvfc.kernels.plant import CompiledRK4

            impl = self._impl = CompiledRK4(self._plant)
        return impl(*args)
