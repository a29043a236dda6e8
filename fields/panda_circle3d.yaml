# Generality: the 7-DOF Franka Emika Panda (redundant: n = 7 > m = 3) tracing a tilted 3-D
# circle, with the plain minimum-norm J^+ (no null-space term): the self-motion is left free.
# Compare fields/panda_circle3d_posture.yaml, the same task with the posture term.
# Region: the circle (radius 0.06 m, plane tilted 30 deg about the world x axis, normal
# (0, 0.5, 0.866)) is centred at (0.38, 0, 0.45) m, 0.08 m in front of and 0.04 m below the
# tool centre point at the reference posture q_ref (example-robot-data's "default" posture,
# tcp at (0.307, 0, 0.487) m), well inside the Panda's 0.85 m reach and away from its
# stretched-out, wrist-aligned and over-the-base singularities. Checked by running it
# (tests/test_generality.py): along the visited path sigma_min(J) >= 0.27 m, far above
# controller.damping.epsilon = 0.02 m (J^+ stays undamped), and no joint leaves its limits.
# Speed 0.15 m/s (one lap in 2.5 s), approach speed 0.1 m/s.
# Gains: K_v_i = 25 1/s x M_ii(q_ref) (rounded): every joint's velocity loop has the rate
# K_v / M ~ 25 1/s, five times the field's convergence rate approach_speed / width = 5 1/s
# (the joint loop must be faster than the field: the paper's condition (45) grows with the
# field's Jacobian bound), and K_v T / M = 0.025 << 1 at T = 1 ms. One scalar K_v cannot do
# both: K_v = 5 is too slow for the shoulder (M22 = 1.55 kg m^2: 3 1/s, the run does not
# converge) and K_v = 20 makes the wrist's discrete loop unstable (M77 = 0.0067: K_v T / M = 3).
# A = 300 1/s (A T = 0.3 at T = 1 ms). Torques stay far below the effort limits (no
# torque_limit needed).
# Start at rest at q0 = q_ref: the tcp 0.032 m off the circle's plane and 0.015 m outside the
# circle; filter at vartheta(0) = 0. Joint 7 does not move the tcp (it lies on its axis).
name: panda_circle3d
description: Panda 7-DOF, tilted 3-D circle r = 0.06 m at 0.15 m/s, no posture term
robot:
  name: panda
  task: xyz
  q0: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
field:
  type: circle3d
  center: [0.38, 0.0, 0.45]
  normal: [0.0, 0.5, 0.8660254]
  radius: 0.06
  speed: 0.15
  approach_speed: 0.1
  width: 0.02
  circulation_width: 0.1
controller:
  Kv: [13.0, 39.0, 25.0, 24.0, 1.1, 1.4, 0.17]
  A: 300.0
  damping: {epsilon: 0.02, lambda_max: 0.02}
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 5.0
  control_period: 0.001
