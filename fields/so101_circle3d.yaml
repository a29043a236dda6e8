# Generality: the SO-ARM101, a small 5-DOF desk arm (gripper locked, fixed base), tracing a
# small horizontal circle with its gripper frame (task xyz; redundant: n = 5 > m = 3).
# Region: circle of radius 0.03 m in the plane z = 0.12 m, centred at (0.25, -0.05, 0.12) m,
# 0.03 m from the gripper frame at the catalog's reference posture q_ref (gripper_frame_link at
# (0.275, -0.048, 0.108) m), mid-reach for this arm (reach ~0.45 m from the shoulder).
# Checked by running it (tests/test_generality.py): along the visited path
# sigma_min(J) >= 0.09 m, above controller.damping.epsilon = 0.02 m (J^+ stays undamped), and
# no joint leaves its limits.
# Scaled to the arm: speed 0.05 m/s (one lap in 3.8 s), approach speed 0.05 m/s over a
# width of 0.01 m (convergence rate 5 1/s, as on the big arms).
# Gains: K_v_i = 25 1/s x M_ii(q_ref) (rounded): tiny (the wrist roll has M55 = 4e-5 kg m^2,
# K_v = 0.001 N m) but the same joint-loop rate of ~25 1/s as on the big arms, five times
# the field's convergence rate, K_v T / M << 1 (see panda_circle3d.yaml).
# A = 300 1/s (A T = 0.3 at T = 1 ms). The URDF has no friction (F_v = 0).
# Start at rest at q0 = q_ref; filter at vartheta(0) = 0.
name: so101_circle3d
description: SO-ARM101 5-DOF desk arm, horizontal circle r = 0.03 m at 0.05 m/s
robot:
  name: so101
  task: xyz
  q0: [0.2, -0.6, 0.7, 0.6, 0.0]
field:
  type: circle3d
  center: [0.25, -0.05, 0.12]
  normal: [0.0, 0.0, 1.0]
  radius: 0.03
  speed: 0.05
  approach_speed: 0.05
  width: 0.01
  circulation_width: 0.05
controller:
  Kv: [0.17, 0.18, 0.2, 0.025, 0.001]
  A: 300.0
  damping: {epsilon: 0.02, lambda_max: 0.02}
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 5.0
  control_period: 0.001
