"""Where the bundled data lives: ``robots/`` (URDFs) and ``fields/`` (scenarios).

In a source tree (a checkout on ``PYTHONPATH``, or an editable install) they are the top-level
folders ``robots/`` and ``fields/`` beside ``pvfc/``. A wheel (``pip install .``) carries them
inside the package as the folders ``pvfc/_robots/`` and ``pvfc/_fields/``: the pyproject maps
each top-level folder to that place (``[tool.setuptools.package-dir]``) and ships its files as
package data (``[tool.setuptools.package-data]``). Neither folder holds an ``__init__.py``: they
are data, and in the wheel ``pvfc/_robots/`` and ``pvfc/_fields/`` are plain folders found by
their path inside the package, never imported.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Literal

_INSTALLED = {"robots": "_robots", "fields": "_fields"}


def data_dir(kind: Literal["robots", "fields"]) -> Path:
    """Return the folder of bundled robots or scenarios.

    Args:
        kind: ``"robots"`` or ``"fields"``.

    Returns:
        An existing directory: ``pvfc/_<kind>`` of an installed copy, else the source tree's
        top-level ``<kind>/``.
    """
    installed = Path(str(resources.files("pvfc"))) / _INSTALLED[kind]
    if installed.is_dir():
        return installed
    return Path(__file__).resolve().parent.parent / kind
