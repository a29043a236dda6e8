# A tilted ellipse on the paper's arm (type: ellipse), sampled at 1 kHz.
# Centre (0.26, 0) m as in the paper's example, semi-axes 0.08 m x 0.045 m, the major axis
# turned 0.5 rad (29 deg) from x towards z. The curve stays between 0.19 and 0.335 m from the
# shoulder (curve_points), inside the band 0.18-0.34 m where the elbow angle keeps well away from
# the singular q2 = 0 and pi (reach 0.52 m): sigma_min(J) stays above 0.1 m along the visited
# path, far above controller.damping.epsilon = 0.02 m, so J^+ is undamped.
# Speed 0.2 m/s on the curve, approach speed 0.15 m/s; gains as in circle.yaml (K_v = 5 N m, the
# paper's; A = 300 1/s, A T = 0.3 at T = 1 ms).
# Start at rest at q0 = (0.33, 1.83) rad: the tip at (0.300, -0.102) m, 0.064 m outside the
# ellipse; filter at vartheta(0) = 0.
name: ellipse
description: 2-link arm, ellipse 0.08 x 0.045 m tilted 0.5 rad at (0.26, 0) m, 0.2 m/s, 1 kHz
robot:
  name: paper_2link
  q0: [0.33, 1.83]
field:
  type: ellipse
  center: [0.26, 0.0]
  semi_axes: [0.08, 0.045]
  angle: 0.5
  speed: 0.2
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
