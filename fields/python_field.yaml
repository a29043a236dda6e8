# A user-written field (type: python): the smooth limit cycle pvfc.fields.examples:vortex,
# v = gain (1 - |e|^2 / r^2) e + (speed / r) [-e2, e1], e = y - centre, on the paper's arm,
# sampled at 1 kHz. Its analytic Jacobian, distance and curve are given too (without
# `jacobian`, finite differences would be used).
# Circle of radius 0.07 m about the paper's centre (0.26, 0) m at 0.2 m/s. Region as in
# circle.yaml: 0.19-0.33 m from the shoulder, far from the singular q2 = 0 and pi:
# sigma_min(J) stays above 0.1 m along the visited path, far above
# controller.damping.epsilon = 0.02 m. nominal_speed repeats params.speed (pvfc cannot read it
# from a callable) and sets the convergence threshold (5 %).
# Gains: this polynomial field has no speed bound; its radial rate |dv/dy| is 2 gain on the
# curve and grows as |e|^2 away from it. The joint loop must be faster than the field
# (the paper's gain condition (45) grows with the field's Jacobian bound k): with gain = 5,
# K_v = 5 N m and a start 0.04 m outside, |dv/dy| ~ 30 1/s beats K_v / M11 ~ 15 1/s and the run
# diverges. Hence gain = 2 1/s (4 1/s on the curve), K_v = 10 N m and a start near the curve.
# A = 300 1/s (A T = 0.3 at T = 1 ms).
# Start at rest at q0 = (0.22, 2.03) rad: the tip at (0.259, -0.090) m, 0.020 m outside the
# cycle; filter at vartheta(0) = 0.
name: python_field
description: 2-link arm, user field pvfc.fields.examples:vortex (radius 0.07 m, 0.2 m/s)
robot:
  name: paper_2link
  q0: [0.22, 2.03]
field:
  type: python
  target: pvfc.fields.examples:vortex
  jacobian: pvfc.fields.examples:vortex_jacobian
  distance: pvfc.fields.examples:vortex_distance
  curve: pvfc.fields.examples:vortex_curve
  dim: 2
  params: {center: [0.26, 0.0], radius: 0.07, speed: 0.2, gain: 2.0}
  size: 0.07
  nominal_speed: 0.2
  center: [0.26, 0.0]
controller:
  Kv: 10.0
  A: 300.0
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 4.0
  control_period: 0.001
