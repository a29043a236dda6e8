"""pvfc: velocity field control of robot arms from joint position measurements only.

The pipeline (see ``README.md`` and the documentation site, ``docs/``)::

    scenario -> config -> Robot -> Field -> Controller -> Loop -> Result -> outputs

Heavy modules are imported lazily; ``import pvfc`` is cheap. From Python::

    import pvfc

    result = pvfc.run("scenario.yaml", {"simulation.duration": 1.0})   # a Result
    df = result.to_dataframe()                                          # pandas extra

``pvfc.run``, ``pvfc.load_scenario`` and ``pvfc.make_controller`` live in :mod:`pvfc.api`.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from pvfc.exceptions import PvfcError

try:
    __version__ = version("pvfc")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

#: the Python API (:mod:`pvfc.api`), imported on first use: ``import pvfc`` loads no Pinocchio
_LAZY = {"run": "pvfc.api", "load_scenario": "pvfc.api", "make_controller": "pvfc.api",
         "Result": "pvfc.result"}

__all__ = ["PvfcError", "Result", "__version__", "load_scenario", "make_controller", "run"]


def __getattr__(name: str):
    """Import the API's names on first use (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pvfc' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
