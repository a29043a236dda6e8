"""Declared capabilities of plug-ins: how the runner and the controller choose a path.

A plug-in class (a field, an estimator, a plant) lists what it supports in the class attribute
``capabilities`` (a ``frozenset`` of the names below). Code that has a special path asks this
module, never ``hasattr`` or ``isinstance``:

* :func:`supports` -- does the object declare the capability (e.g. an estimator's continuous-time
  form, which ``simulation.mode: continuous`` needs)?
* :func:`fast_entry` -- the object's fast entry point for a declared *kernel* capability, or
  ``None`` when a subclass overrides one of the evaluations the kernel stands for without
  declaring the capability again itself. Such a subclass then takes the general path, so the
  kernel never silently bypasses the user's override.

The contract is in ``shared/DESIGN.md`` ("Capabilities, not type checks").
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable
from typing import Any

__all__ = [
    "AUTO_GAINS",
    "CONTINUOUS",
    "DRIVER",
    "ESTIMATOR",
    "FUSED",
    "INSPECT",
    "KERNEL",
    "LAW_STATE",
    "SAFETY",
    "SAMPLED",
    "TUNE",
    "declaring_class",
    "fast_entry",
    "own_method",
    "supports",
]

#: An estimator with a continuous-time form (``initial_state``, ``xi``, ``derivative``), so it
#: can run in ``simulation.mode: continuous``. A field or plant never needs it.
CONTINUOUS = "continuous"
#: A compiled (Numba) kernel that evaluates the same as the class's NumPy methods.
KERNEL = "kernel"

# -- controller capabilities (issue 31, docs/CONTRACTS.md; declared by pvfc.controllers laws)
#: A controller usable in ``simulation.mode: sampled``.
SAMPLED = "sampled"
#: A controller whose velocity comes from any pvfc estimator (``estimator.type``).
ESTIMATOR = "estimator"
#: A controller with its own state (flywheel, integral), integrated by the continuous mode.
LAW_STATE = "law_state"
#: A controller that may run behind the safety layer (:mod:`pvfc.safety`).
SAFETY = "safety"
#: A controller with the compiled step and the fused sampled period (:mod:`pvfc.kernels`).
FUSED = "fused"
#: A controller whose gain conditions ``pvfc tune`` checks ((31)-(39)).
TUNE = "tune"
#: A controller ``pvfc inspect`` may report on (it needs the robot model only).
INSPECT = "inspect"
#: A controller whose gains all have defaults from the model at q0 (:mod:`pvfc.auto`).
AUTO_GAINS = "auto_gains"
#: A controller a hardware driver may run (positions and the robot's clock in, torque out).
DRIVER = "driver"


def _caps(cls: type) -> frozenset[str]:
    return frozenset(getattr(cls, "capabilities", frozenset()))


def supports(obj: Any, capability: str) -> bool:
    """True if ``obj`` (an instance or a class) declares ``capability``.

    Args:
        obj: a field, estimator or plant, or its class.
        capability: one of the module's capability names.
    """
    cls = obj if isinstance(obj, type) else type(obj)
    return capability in _caps(cls)


def declaring_class(cls: type, capability: str) -> type | None:
    """The most derived class in ``cls``'s MRO whose own body declares ``capability``."""
    for klass in cls.__mro__:
        own = klass.__dict__.get("capabilities")
        if own is not None and capability in own:
            return klass
    return None


def _owner(cls: type, name: str) -> type | None:
    for klass in cls.__mro__:
        if name in klass.__dict__:
            return klass
    return None


def fast_entry(
    obj: Any, capability: str, entry: str, evaluations: Iterable[str]
) -> Callable[..., Any] | None:
    """The bound fast entry ``entry`` of ``obj`` if it may stand for ``evaluations``, else None.

    It is returned only when ``type(obj)`` declares ``capability`` and no class *below* the one
    that declares it (re)defines any of ``evaluations`` (for a field: ``velocity``,
    ``jacobian``, ...; for an estimator: ``update``). A subclass that overrides an evaluation
    must declare the capability in its own class body (and provide a matching ``entry``) to
    keep the fast path.

    Args:
        obj: the plug-in instance.
        capability: the kernel capability (e.g. :data:`KERNEL`).
        entry: the name of the fast method (e.g. ``"_eval_floats"``).
        evaluations: names of the public methods the fast method is equivalent to.
    """
    cls = type(obj)
    if capability not in _caps(cls):
        return None
    decl = declaring_class(cls, capability)
    if decl is None:
        return None
    mro = cls.__mro__
    below = set(mro[: mro.index(decl)])
    for name in (*evaluations, entry):
        owner = _owner(cls, name)
        if owner is None or (owner in below and name != entry):
            return None
    fn = getattr(obj, entry, None)
    return fn if callable(fn) else None


def own_method(obj: Any, name: str, owner: str) -> bool:
    """Whether ``obj.name`` is pvfc's own method ``owner.name`` (not overridden, not patched).

    For code that stands in for a method with a faster form (the compiled step, the fused
    simulation period): it may do so only while the object would call pvfc's own code.
    Compared by the function's module and qualified name (no import of the owner's module,
    so no import circle), so a subclass override, a function patched onto the class (e.g. a
    test's spy) or an instance attribute of that name all count as changed.

    Args:
        obj: the instance.
        name: the method's name.
        owner: the defining class's dotted path, e.g. ``"pvfc.controller.VelocityFieldController"``.
    """
    if name in getattr(obj, "__dict__", {}):
        return False
    fn = getattr(type(obj), name, None)
    module, _, cls = owner.rpartition(".")
    return (getattr(fn, "__module__", None) == module
            and getattr(fn, "__qualname__", None) == f"{cls}.{name}")


#: deprecated names (issue 29) -> (value, what to use instead); removed in the next version
_DEPRECATED = {
    "FLOATS2": ("floats2", "no code path reads the 2 x 2 plain-float entries any more (the "
                "compiled step, pvfc.kernels, retired the controller's 2 x 2 step); declare "
                "KERNEL with a kernel instead"),
}


def __getattr__(name: str) -> Any:
    """Deprecated names: the value, with a DeprecationWarning (PEP 562)."""
    if name in _DEPRECATED:
        value, instead = _DEPRECATED[name]
        warnings.warn(f"pvfc.capabilities.{name} is deprecated and will be removed in the next "
                      f"version: {instead}", DeprecationWarning, stacklevel=2)
        return value
    raise AttributeError(f"module 'pvfc.capabilities' has no attribute {name!r}")
