# Generality: the 6-DOF Unitree Z1 (gripper locked) tracing a tilted 3-D ellipse with its
# end-effector position (task xyz: 3 of 6 DOF used, the rest is self-motion).
# Region: ellipse 0.08 m x 0.05 m in a plane tilted 27 deg about the world y axis (normal
# (0.5, 0, 1)), centred at (0.30, 0, 0.45) m, 0.06 m below the end-effector at the catalog's
# reference posture q_ref (gripperStator at (0.294, 0.020, 0.509) m), mid-reach (Z1 reach
# ~0.74 m), elbow bent. Checked by running it (tests/test_generality.py): along the visited
# path sigma_min(J) >= 0.24 m, far above controller.damping.epsilon = 0.02 m (J^+ stays
# undamped), and no joint leaves its limits.
# Speed 0.15 m/s (one lap in 2.8 s), approach speed 0.1 m/s.
# Gains: K_v_i = 25 1/s x M_ii(q_ref) (rounded), a joint-loop rate of ~25 1/s on every joint,
# five times the field's convergence rate approach_speed / width = 5 1/s, K_v T / M << 1
# (see panda_circle3d.yaml). A = 300 1/s (A T = 0.3 at T = 1 ms).
# Start at rest at q0 = q_ref; filter at vartheta(0) = 0.
name: z1_ellipse3d
description: Unitree Z1 6-DOF, tilted 3-D ellipse 0.08 x 0.05 m at 0.15 m/s
robot:
  name: z1
  task: xyz
  q0: [0.0, 1.3, -1.2, -0.3, 0.2, 0.3]
field:
  type: ellipse3d
  center: [0.30, 0.0, 0.45]
  normal: [0.5, 0.0, 1.0]
  semi_axes: [0.08, 0.05]
  speed: 0.15
  approach_speed: 0.1
  width: 0.02
  circulation_width: 0.1
controller:
  Kv: [4.2, 16.0, 7.6, 1.3, 0.56, 0.019]
  A: 300.0
  damping: {epsilon: 0.02, lambda_max: 0.02}
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 5.0
  control_period: 0.001
