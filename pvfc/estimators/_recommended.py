"""The recommended estimator per condition (generated: do not edit by hand).

Written by ``benchmarks/bench_estimator_study.py --defaults``.

Each entry: control period T [ms], encoder counts, noise [counts], the estimator
of lowest J = contour error RMS + 1e-4 m/(N m) x torque chatter at its derived
defaults (paper arm, 2 s circle), and that run's contour error RMS [mm].
"""

DATE = None
RECOMMENDED: list = []
