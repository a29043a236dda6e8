# Generality: the 6-DOF Universal Robots UR5 on a full pose task (robot.task: pose, m = 6):
# the tool flange traces a horizontal ellipse, like a pen drawing on a table, while its
# orientation is held fixed, tool z axis pointing straight down (type: pose = a 3-D position
# field + orientation regulation omega = -k_R log(R R_t^T)).
# Region: ellipse 0.10 m x 0.06 m (major axis along world x) in the horizontal plane
# z = 0.29 m, centred at (0.55, 0.11, 0.29) m, 0.076 m along -x from the flange at the
# catalog's reference posture q_ref (flange at (0.626, 0.109, 0.290) m: 0.024 m inside the
# ellipse, on its major axis), mid-reach (UR5 reach 0.85 m), elbow bent (q3 ~ 1.5 rad, away
# from the elbow singularity q3 = 0), the wrist centre far from the shoulder axis and
# q5 ~ -pi/2 (away from the wrist singularity q5 = 0). Checked by running
# it (tests/test_generality.py): along the visited path sigma_min(J) >= 0.2 (J mixes [m] and
# [rad] rows), far above controller.damping.epsilon = 0.02, and no joint leaves its limits.
# Target orientation rpy = (pi, 0, -pi/2): straight down; q_ref's flange is tilted 0.029 rad
# from it, so the orientation part converges too (at rate k_R = 2 1/s).
# Speed 0.15 m/s (one lap in 3.4 s), approach speed 0.1 m/s.
# Gains: K_v_i = 25 1/s x M_ii(q_ref) (rounded), a joint-loop rate of ~25 1/s on every joint,
# five times the field's convergence rate approach_speed / width = 5 1/s, K_v T / M << 1
# (see panda_circle3d.yaml for why one scalar K_v does not fit an industrial arm).
# A = 300 1/s (A T = 0.3 at T = 1 ms). The UR5 URDF has no friction (F_v = 0): the loop
# converges without it. Torques stay far below the effort limits (no torque_limit).
# Start at rest at q0 = q_ref; filter at vartheta(0) = 0.
name: ur5_pose
description: UR5 6-DOF pose task, horizontal ellipse 0.10 x 0.06 m at 0.15 m/s, tool pointing down
robot:
  name: ur5
  task: pose
  q0: [0.0, -1.2, 1.5, -1.9, -1.5707963, 0.0]
field:
  type: pose
  k_R: 2.0
  rpy: [3.141592653589793, 0.0, -1.5707963267948966]
  position:
    type: ellipse3d
    center: [0.55, 0.11, 0.29]
    normal: [0.0, 0.0, 1.0]
    semi_axes: [0.10, 0.06]
    axis: [1.0, 0.0, 0.0]
    speed: 0.15
    approach_speed: 0.1
    width: 0.02
    circulation_width: 0.1
controller:
  Kv: [42.0, 68.0, 21.0, 6.0, 6.3, 0.43]
  A: 300.0
  damping: {epsilon: 0.02, lambda_max: 0.02}
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 5.0
  control_period: 0.001
