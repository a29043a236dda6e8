"""Compile (or load) every kernel once: ``python -m pvfc.kernels.warm`` (``./run tests`` does).

On a fresh install the first use of the compiled step compiles the kernels (see
``benchmarks/bench_coldstart.py``); running this first fills the cache (:func:`pvfc.kernels.
cache_dir`) so that test workers, Dask workers and runs only load it. Prints the time taken.
"""

from __future__ import annotations

import time


def main() -> float:
    """Step a 2-D controller, a plant and a short sampled run once each; return the seconds."""
    import numpy as np

    from pvfc import fields, kernels
    from pvfc.controller import VelocityFieldController
    from pvfc.estimators import PositionFilter
    from pvfc.robot import load_robot
    from pvfc.sim import Plant

    t0 = time.perf_counter()
    if not kernels.jit_enabled():
        print("pvfc.kernels.warm: PVFC_NO_JIT is set, nothing to compile")
        return 0.0
    r = load_robot("paper_2link")
    c = VelocityFieldController(r, fields.make({"type": "paper_circle"}), PositionFilter(2), 5.0)
    q0 = np.array([0.5, 1.2])
    c.reset(q0)
    c.step(q0 + 1e-3, 1e-3)
    Plant(r).rk4(q0, np.zeros(2), np.zeros(2), 1e-3)
    # the fused sampled period (pvfc.kernels.period): a few periods of a sampled run
    from pvfc.sim import SimulationConfig, simulate

    simulate(c, Plant(r), q0, config=SimulationConfig(duration=0.005, control_period=1e-3))
    fk = kernels.field_kernel(fields.make({"type": "circle"}))
    fk(np.array([0.3, 0.05]))
    dt = time.perf_counter() - t0
    print(f"pvfc.kernels.warm: kernels ready in {dt:.1f} s (cache: {kernels.cache_dir()})")
    return dt


if __name__ == "__main__":
    main()
