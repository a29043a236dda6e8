# A peanut on the paper's arm (type: cassini: |y - f1| |y - f2| = b^2, non-convex for
# a < b < a sqrt(2)), sampled at 1 kHz.
# Foci 0.065 m either side of the paper's centre (0.26, 0) m along z (angle pi/2), b = 0.072 m
# (b / a = 1.11: a marked waist). The curve stays between 0.22 and 0.31 m from the shoulder
# (curve_points), inside the band 0.18-0.34 m that keeps the elbow far from the singular
# q2 = 0 and pi: sigma_min(J) stays above 0.1 m along the visited path, far above
# controller.damping.epsilon = 0.02 m.
# Speed 0.15 m/s (the waist bends the path the other way: a non-convex test), approach speed
# 0.15 m/s; gains as in circle.yaml (K_v = 5 N m; A = 300 1/s, A T = 0.3 at T = 1 ms).
# Start at rest at q0 = (0.33, 1.83) rad: the tip at (0.300, -0.102) m, 0.021 m below the lower lobe;
# filter at vartheta(0) = 0.
name: cassini
description: 2-link arm, Cassini-oval peanut (a = 0.065 m, b = 0.072 m) at (0.26, 0) m, 0.15 m/s
robot:
  name: paper_2link
  q0: [0.33, 1.83]
field:
  type: cassini
  center: [0.26, 0.0]
  a: 0.065
  b: 0.072
  angle: 1.5707963267948966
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
