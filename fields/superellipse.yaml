# A rounded rectangle on the paper's arm (type: superellipse, |u/a|^4 + |v/b|^4 = 1), 1 kHz.
# The shape of a pocket or a plate edge: half-widths 0.07 m (x) by 0.05 m (z) about the paper's
# centre (0.26, 0) m, exponent 4 (straight-ish sides, round corners; an even integer keeps f
# smooth). The curve stays between 0.19 and 0.33 m from the shoulder (curve_points), inside
# the band 0.18-0.34 m that keeps the elbow far from the singular q2 = 0 and pi: sigma_min(J)
# stays above 0.1 m on the visited path, far above controller.damping.epsilon = 0.02 m.
# Speed 0.15 m/s (lower than on the circle: the corners turn the velocity quickly), approach
# speed 0.15 m/s; gains as in circle.yaml (K_v = 5 N m; A = 300 1/s, A T = 0.3 at T = 1 ms).
# Start at rest at q0 = (0.33, 1.83) rad: the tip at (0.300, -0.102) m, 0.053 m below the
# lower side; filter at vartheta(0) = 0.
name: superellipse
description: 2-link arm, rounded rectangle 0.14 x 0.10 m (exponent 4) at (0.26, 0) m, 0.15 m/s
robot:
  name: paper_2link
  q0: [0.33, 1.83]
field:
  type: superellipse
  center: [0.26, 0.0]
  half_widths: [0.07, 0.05]
  exponent: 4.0
  angle: 0.0
  speed: 0.15
  approach_speed: 0.15
  width: 0.02
  circulation_width: 0.1
controller:
  Kv: 5.0
  A: 300.0
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 4.0
  control_period: 0.001
