"""The recommended estimator per condition (generated: do not edit by hand).

Written by ``benchmarks/bench_estimator_study.py --defaults``.

Each entry: control period T [ms], encoder counts, noise [counts], the estimator
of lowest J = contour error RMS + 1e-4 m/(N m) x torque chatter at its derived
defaults (paper arm, 2 s circle), and that run's contour error RMS [mm].
"""

DATE = '2026-12-18'
RECOMMENDED = [
    (0.125, '2^11', 0, 'high_gain', 0.1377),
    (0.125, '2^11', 2, 'high_gain', 1.1112),
    (0.125, '2^14', 0, 'high_gain', 0.0428),
    (0.125, '2^14', 2, 'high_gain', 0.1037),
    (0.125, '2^18', 0, 'high_gain', 0.0563),
    (0.125, '2^18', 2, 'high_gain', 0.053),
    (0.5, '2^11', 0, 'high_gain', 0.171),
    (0.5, '2^11', 2, 'filter', 1.2921),
    (0.5, '2^14', 0, 'least_squares', 0.0854),
    (0.5, '2^14', 2, 'high_gain', 0.2377),
    (0.5, '2^18', 0, 'least_squares', 0.0755),
    (0.5, '2^18', 2, 'kalman', 0.0664),
    (2.0, '2^11', 0, 'high_gain', 0.7103),
    (2.0, '2^11', 2, 'filter', 1.7038),
    (2.0, '2^14', 0, 'kalman', 0.4544),
    (2.0, '2^14', 2, 'filter', 0.7493),
    (2.0, '2^18', 0, 'difference', 0.6702),
    (2.0, '2^18', 2, 'levant', 0.6753),
    (4.0, '2^11', 0, 'filter', 1.3335),
    (4.0, '2^11', 2, 'filter', 1.9748),
    (4.0, '2^14', 0, 'levant', 1.11),
    (4.0, '2^14', 2, 'high_gain', 1.1786),
    (4.0, '2^18', 0, 'difference', 1.1058),
    (4.0, '2^18', 2, 'difference', 1.1034),
]
