# Generality: the 6-DOF Kinova Jaco j2s6s200 (three continuous joints: Pinocchio stores them as
# cos/sin, nq = 9; pvfc controls the six joint angles) tracing a tilted 3-D circle with its
# end-effector position (task xyz: 3 of 6 DOF used, the rest is self-motion).
# Region: circle of radius 0.05 m in a plane tilted about the world x axis (normal (0, 0.4, 1)),
# centred at (0.09, -0.55, 0.60) m, 0.04 m from the end-effector at the catalog's reference
# posture q_ref (j2s6s200_end_effector at (0.088, -0.587, 0.619) m, where sigma(J) =
# 0.81, 0.65, 0.22 m), mid-reach, elbow bent. Checked by running it (tests/test_generality.py):
# along the visited path sigma_min(J) stays far above controller.damping.epsilon = 0.02 m (J^+
# stays undamped) and no joint leaves its limits; pvfc's reach check solves the IK along the
# circle before the run.
# Speed 0.1 m/s (one lap in 3.1 s), approach speed 0.1 m/s.
# Gains: K_v_i = 25 1/s x M_ii(q_ref) (rounded), as for the other arms (see panda_circle3d.yaml);
# A = 300 1/s (A T = 0.3 at T = 1 ms).
# Start at rest at q0 = q_ref; filter at vartheta(0) = 0.
name: kinova_circle3d
description: Kinova Jaco 6-DOF (3 continuous joints), tilted 3-D circle r = 0.05 m at 0.1 m/s
robot:
  name: kinova
  task: xyz
  q0: [0.0, 3.6, 1.3, 0.3, 1.6, 0.2]
field:
  type: circle3d
  center: [0.09, -0.55, 0.60]
  normal: [0.0, 0.4, 1.0]
  radius: 0.05
  speed: 0.1
  approach_speed: 0.1
  width: 0.02
  circulation_width: 0.1
controller:
  Kv: [12.4, 17.9, 5.4, 0.78, 0.77, 0.019]
  A: 300.0
  damping: {epsilon: 0.02, lambda_max: 0.02}
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 5.0
  control_period: 0.001
