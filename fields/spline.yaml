# A closed contour given by points, as exported from CAD (type: spline: a periodic cubic spline
# through the points), on the paper's arm, sampled at 1 kHz.
# Eight points of a kidney-shaped part outline about the paper's centre (0.26, 0) m, with a
# dent on the shoulder side at (0.235, 0) m (non-convex). The spline stays between 0.22 and
# 0.33 m from the shoulder (curve_points), inside the band 0.18-0.34 m that keeps the elbow far
# from the singular q2 = 0 and pi: sigma_min(J) stays above 0.1 m along the visited path,
# far above controller.damping.epsilon = 0.02 m.
# Speed 0.15 m/s, approach speed 0.15 m/s; gains as in circle.yaml (K_v = 5 N m;
# A = 300 1/s, A T = 0.3 at T = 1 ms).
# Start at rest at q0 = (0.33, 1.83) rad: the tip at (0.300, -0.102) m, 0.039 m outside the
# contour; filter at vartheta(0) = 0.
name: spline
description: 2-link arm, closed kidney-shaped spline through 8 CAD points about (0.26, 0) m
robot:
  name: paper_2link
  q0: [0.33, 1.83]
field:
  type: spline
  points:            # [x, z] [m], counter-clockwise
    - [0.330, 0.000]
    - [0.310, 0.050]
    - [0.260, 0.070]
    - [0.220, 0.060]
    - [0.235, 0.000]
    - [0.220, -0.060]
    - [0.260, -0.070]
    - [0.310, -0.050]
  closed: true
  speed: 0.15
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
