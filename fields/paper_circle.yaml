# The paper's Section 5 example: the two-link direct-drive arm of Appendix B tracing a circle.
# Gains as in the paper (K_v = diag(5, 5), A = diag(1000, 1000)); continuous-time simulation
# like the paper's. The paper gives no initial state: we start at rest at q0 = (0.5, 1.2) rad,
# the end-effector at (0.382, -0.195) m, 0.145 m outside the circle, with the filter at
# vartheta(0) = 0 (x(0) = -q(0) - A^-1 omega_d(q(0)); PAPER-NOTES item 5).
name: paper_circle
description: Paper Section 5 - 2-link arm, circle of radius 0.085 m at (0.26, 0) m, v0 = 0.65 m/s
robot:
  name: paper_2link
  q0: [0.5, 1.2]
field:
  type: paper_circle
  center: [0.26, 0.0]
  radius: 0.085
  k0: 0.65
  v0: 0.65
  C: 50.0
  eps: 0.00075
controller:
  Kv: 5.0
  A: 1000.0
estimator:
  type: filter
simulation:
  mode: continuous
  duration: 3.0
  control_period: 0.001
