"""Output visualisation of a run: PNG plots and an offline 3-D animation.

This is an edge of the program: it takes a :class:`~pvfc.result.Result` (and the field and the
robot it came from) and writes files. Nothing here is imported by the numerical core, and
matplotlib is imported only when a plot is drawn (through its object-oriented API with the Agg
canvas; pyplot is never used, so no global backend state is touched).

- :func:`plot_all` and the single plots :func:`plot_field_path`, :func:`plot_field_error`,
  :func:`plot_torques`, :func:`plot_estimator` (module :mod:`pvfc.viz.plots`).
- :func:`write_animation`: a self-contained meshcat HTML file that plays the run offline
  (module :mod:`pvfc.viz.animation`, the entry; :mod:`pvfc.viz.scene` builds what is drawn,
  with :mod:`pvfc.viz.robot_visuals` for the robot, and :mod:`pvfc.viz.animation_html` writes
  the page).
- :func:`plot_sweep`: a sweep's metric over its grid (module :mod:`pvfc.viz.sweep_plots`).
- :mod:`pvfc.viz.browser`: headless-Chromium screenshots of such a file (used by the tests).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "plot_all": "pvfc.viz.plots",
    "plot_field_path": "pvfc.viz.plots",
    "plot_field_error": "pvfc.viz.plots",
    "plot_torques": "pvfc.viz.plots",
    "plot_estimator": "pvfc.viz.plots",
    "write_animation": "pvfc.viz.animation",
    "build_animation_html": "pvfc.viz.animation",
    "plot_sweep": "pvfc.viz.sweep_plots",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import the public functions on first use (keeps ``import pvfc.viz`` cheap)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'pvfc.viz' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
