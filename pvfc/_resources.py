"""Where the bundled data lives: ``robots/`` (URDFs) and ``fields/`` (scenarios).

In an installed package they are the package data ``pvfc._robots`` and ``pvfc._fields``; in a
source tree (or an editable install that does not map them) they are the top-level folders.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Literal

_PACKAGES = {"robots": "pvfc._robots", "fields": "pvfc._fields"}


def data_dir(kind: Literal["robots", "fields"]) -> Path:
    """Return the folder of bundled robots or scenarios.

    Args:
        kind: ``"robots"`` or ``"fields"``.

    Returns:
        An existing directory.
    """
    try:
        path = Path(str(resources.files(_PACKAGES[kind])))
        if path.is_dir():
            return path
    except ModuleNotFoundError:
        pass
    return Path(__file__).resolve().parent.parent / kind
