# Point-to-point motion on the paper's arm: a point attractor (type: attractor,
# v = -v_max tanh(k |e| / v_max) e / |e|), sampled at 1 kHz.
# From the start the tip runs at up to v_max = 0.2 m/s along a straight line to the target
# (0.22, 0.08) m and stops there (near it, v = -k e with k = 5 1/s). Start and target are
# 0.317 and 0.234 m from the shoulder and the segment between them stays 0.23-0.32 m from it,
# inside the band 0.18-0.34 m that keeps the elbow far from the singular q2 = 0 and pi:
# sigma_min(J) stays above 0.1 m along the visited path, far above
# controller.damping.epsilon = 0.02 m.
# Gains as in circle.yaml (K_v = 5 N m; A = 300 1/s, A T = 0.3 at T = 1 ms). The field error
# converges as the arm comes to rest: v = 0 and ydot = 0 at the target.
# Start at rest at q0 = (0.33, 1.83) rad: the tip at (0.300, -0.102) m, 0.199 m from the
# target; filter at vartheta(0) = 0.
name: attractor
description: 2-link arm, point attractor to (0.22, 0.08) m, at most 0.2 m/s
robot:
  name: paper_2link
  q0: [0.33, 1.83]
field:
  type: attractor
  target: [0.22, 0.08]
  gain: 5.0
  max_speed: 0.2
controller:
  Kv: 5.0
  A: 300.0
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 3.0
  control_period: 0.001
