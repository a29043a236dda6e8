"""pvfc: velocity field control of robot arms from joint position measurements only.

The pipeline (see ``README.md`` and the documentation site, ``docs/``)::

    scenario -> config -> Robot -> Field -> Controller -> Loop -> Result -> outputs

Heavy modules are imported lazily; ``import pvfc`` is cheap.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from pvfc.exceptions import PvfcError

try:
    __version__ = version("pvfc")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["PvfcError", "__version__"]
