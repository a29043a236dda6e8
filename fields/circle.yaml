# A circle on the paper's arm with the general contour family (type: circle), sampled at 1 kHz.
# Same centre as the paper's example, (0.26, 0) m, with radius 0.07 m: the curve stays between
# 0.19 and 0.33 m from the shoulder, inside the band 0.18-0.34 m where the elbow angle q2 stays
# within about 1.7-2.4 rad, far from the singular q2 = 0 and pi (reach 0.52 m); along the visited
# path sigma_min(J) > 0.1 m, well above controller.damping.epsilon = 0.02 m, so J^+ is the exact
# J^T (J J^T)^-1 (tests/test_scenarios.py checks the band and sigma_min on every 2-D curve).
# Speed 0.2 m/s on the curve (about one turn in 2.2 s), approach speed 0.15 m/s.
# Gains: the paper's K_v = 5 N m; A = 300 1/s so that A T = 0.3 < 1 at T = 1 ms, where the
# filter is still a filter and not a backward difference (PAPER-NOTES, discrete time).
# Start at rest at q0 = (0.33, 1.83) rad: the tip at (0.300, -0.102) m, 0.038 m outside the
# circle; the filter starts at vartheta(0) = 0 (PAPER-NOTES item 5).
name: circle
description: 2-link arm, circle field r = 0.07 m at (0.26, 0) m, 0.2 m/s, sampled at 1 kHz
robot:
  name: paper_2link
  q0: [0.33, 1.83]
field:
  type: circle
  center: [0.26, 0.0]
  radius: 0.07
  speed: 0.2
  approach_speed: 0.15
  width: 0.02
  circulation_width: 0.1
  direction: ccw
controller:
  Kv: 5.0
  A: 300.0
estimator:
  type: filter
  discretization: implicit
simulation:
  mode: sampled
  duration: 4.0
  control_period: 0.001
