# Generality: the paper's Section 5 field on another planar arm, example-robot-data's double
# pendulum (2 DOF, joints about world x, task plane y-z), scaled to its size, sampled at 1 kHz.
# Geometry (from robot.ee_position): shoulder at (y, z) = (0, 0.035) m, l1 = 0.10 m (joint 2
# 0.1 m above joint 1), l2 = 0.22 m (the catalog's tip frame); q = 0 points straight up; reach
# l1 + l2 = 0.32 m, and points closer than l2 - l1 = 0.12 m to the shoulder are unreachable.
# Scaling: with s = 0.32 / 0.52 (the reach ratio to the paper's arm), y' = s y maps the paper's
# field onto v'(y') = s v(y) (same time scale) when radius' = s r0 = 0.0523 m, k0' = v0' =
# s 0.65 = 0.4 m/s, C' = C / s^2 = 132 m^-2, eps' = s^3 eps = 1.75e-4 m^3. The centre cannot
# be scaled too: at s 0.26 = 0.16 m from the shoulder the circle would pass 0.108 m from
# it, inside the unreachable disc; it sits mid-annulus instead, 0.22 m from the shoulder on the
# horizontal, at (-0.22, 0.035) m (the mirror image of the paper's set-up), so the circle
# spans 0.168-0.272 m from the shoulder, elbow angle ~1.2-2.3 rad, away from the singular
# q2 = 0 and pi. Checked by running it (tests/test_generality.py): along the visited path
# sigma_min(J) >= 0.05 m, above controller.damping.epsilon = 0.02 m, no limits (the catalog
# gives this pendulum unlimited rotation).
# Gains: K_v_i = 50 1/s x M_ii(q_ref) (rounded): a joint-loop rate of ~50 1/s (the paper's
# arm with K_v = 5 N m has ~15 1/s on its shoulder; this field turns faster: 0.4 m/s on a
# 0.05 m radius). A = 300 1/s (A T = 0.3 at T = 1 ms). Peak torques ~1 and 0.5 N m, within
# the catalog's effort limits (2.5, 1.0) N m (no torque_limit needed).
# Start at rest at q0 = q_ref = (0.5, 1.0) rad: the tip at (-0.267, 0.138) m, 0.061 m outside
# the circle (the paper's start, 0.145 m outside, scaled: 0.089 m); filter at vartheta(0) = 0.
name: double_pendulum_paper
description: double pendulum (plane y-z), the paper's circle field scaled by 0.615, 0.4 m/s
robot:
  name: double_pendulum
  q0: [0.5, 1.0]
field:
  type: paper_circle
  center: [-0.22, 0.035]
  radius: 0.0523
  k0: 0.4
  v0: 0.4
  C: 132.0
  eps: 0.000175
controller:
  Kv: [0.61, 0.23]
  A: 300.0
  damping: {epsilon: 0.02, lambda_max: 0.02}
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 4.0
  control_period: 0.001
