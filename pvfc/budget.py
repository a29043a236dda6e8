"""pvfc's work budget: the most work one command takes on, checked before the work starts.

Every file or option a user hands pvfc may be hostile (docs/testing.md): a grid of 10^9 cells,
``simulation.substeps: 200000``, a 1000 s continuous run, a 500-joint URDF, a demonstration of
a million rows or ``--samples 1000000000`` would each run for hours or end out of memory. Each
is refused up front (exit 2, one line naming the key or option and the limit) when it exceeds
the budget below. The figures leave room for every bundled scenario, benchmark and study; each
is a module constant (the one place to read or raise them), and the sweep's cell count also
has a command-line option (``pvfc sweep --max-cells N``).

=============================  ==============================================================
limit                          what it bounds
=============================  ==============================================================
:data:`MAX_SWEEP_CELLS`        runs of one sweep: grid points x max(1, ``--samples``);
                               ``--max-cells`` raises it
:data:`MAX_PLANT_STEPS`        plant RK4 steps of a sampled run: control steps x substeps
                               (~1 to 10 us each: about a minute on a small arm)
:data:`MAX_CONTINUOUS_DURATION`  simulated time of a continuous-mode run [s] (the ODE solver
                               at ``rtol`` 1e-9 takes ~2-3 s of CPU a simulated second)
:data:`MAX_TUNE_SAMPLES`       configurations ``pvfc tune --samples`` evaluates
:data:`MAX_DEMO_ROWS`          rows of a demonstration file for ``pvfc learn``
:data:`MAX_URDF_JOINTS`        joints of a URDF (all kinds, fixed ones included)
=============================  ==============================================================

The time-series log has its own memory bound (:data:`pvfc.sim.record.LOG_MEMORY_LIMIT`).
"""

from __future__ import annotations

__all__ = [
    "MAX_CONTINUOUS_DURATION",
    "MAX_DEMO_ROWS",
    "MAX_PLANT_STEPS",
    "MAX_SWEEP_CELLS",
    "MAX_TUNE_SAMPLES",
    "MAX_URDF_JOINTS",
]

#: runs of one sweep (grid points x max(1, samples)); ``pvfc sweep --max-cells`` raises it
MAX_SWEEP_CELLS = 10_000
#: plant RK4 steps of one sampled run (control steps x substeps; ~1-10 us each)
MAX_PLANT_STEPS = 20_000_000
#: simulated time of one continuous-mode run [s] (the paper's arm at rtol 1e-9 takes ~2-3 s of
#: CPU a simulated second: about a minute at the limit)
MAX_CONTINUOUS_DURATION = 30.0
#: configurations of ``pvfc tune --samples`` (~4 ms of CPU each on the paper's arm: under a
#: minute at the limit)
MAX_TUNE_SAMPLES = 10_000
#: rows of a demonstration table (``pvfc learn --demo``): the fit takes ~1-3 ms a row (the
#: 7 000 rows of a LASA shape: seconds), so about a minute at the limit
MAX_DEMO_ROWS = 20_000
#: joints of one URDF (every ``<joint>`` element of the robot)
MAX_URDF_JOINTS = 128
