# Generality: the 7-DOF UFactory xArm7 (redundant, n = 7 > m = 3) tracing a vertical 3-D
# circle in front of it, like drawing on a wall (plane normal along world x).
# Region: circle of radius 0.08 m centred at (0.40, 0, 0.45) m, 0.07 m below the end-effector
# at the catalog's reference posture q_ref (link_eef at (0.387, 0, 0.519) m), mid-reach
# (xArm7 reach ~0.75 m), elbow bent (q4 = 1.2 rad), away from stretched-out and wrist-aligned
# singularities. Checked by running it (tests/test_generality.py): along the visited path
# sigma_min(J) >= 0.23 m, far above controller.damping.epsilon = 0.02 m (J^+ stays undamped),
# and no joint leaves its limits. The self-motion is left free (no posture term): over the
# few laps of this run the drift stays small (see the joint drift in the robots table).
# Speed 0.15 m/s (one lap in 3.4 s), approach speed 0.1 m/s.
# Gains: automatic (controller.Kv: null, pvfc.auto): the sampled loop's bound keeps mu_max,
# the largest eigenvalue of T M(q)^-1 K_v over the start and the circle, at 1.2 <= 4/3. The
# hand-set K_v_i = 25 1/s x M_ii(q_ref) used before gave mu_max = 2.4, past the linearised
# loop's stability limit 2 (the light wrist is driven through M^-1 by the heavy joints' torques;
# pvfc now warns about such given gains). A = 300 1/s (A T = 0.3 at T = 1 ms).
# Plant integration: the xArm7 URDF's joint damping (F_v = 10 ... 2 N m s/rad) is stiff on the
# light wrist: joint 7 has M77 = 1.4e-4 kg m^2 and F_v = 2 N m s/rad, a time constant of
# 70 us, and RK4 at h = T = 1 ms is unstable (the run blows up in 2 ms). substeps: auto (the
# default) picks 10 (h = 0.1 ms, h F_v / M <= 1.5, inside RK4's stability interval of 2.78).
# Start at rest at q0 = q_ref; filter at vartheta(0) = 0. Joint 7 does not move link_eef
# (it lies on its axis).
name: xarm7_circle3d
description: xArm7 7-DOF, vertical 3-D circle (r = 0.08 m, 0.15 m/s) in front of the arm
robot:
  name: xarm7
  task: xyz
  q0: [0.0, -0.3, 0.0, 1.2, 0.0, 1.5, 0.0]
field:
  type: circle3d
  center: [0.40, 0.0, 0.45]
  normal: [1.0, 0.0, 0.0]
  radius: 0.08
  speed: 0.15
  approach_speed: 0.1
  width: 0.02
  circulation_width: 0.1
controller:
  Kv: null
  A: 300.0
  damping: {epsilon: 0.02, lambda_max: 0.02}
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 5.0
  control_period: 0.001
