# A composed field on the paper's arm: scale(sum(circle, attractor)), sampled at 1 kHz.
# The primary term is a circle of radius 0.07 m about the paper's centre (0.26, 0) m at
# 0.1 m/s; a weak attractor (at most 0.01 m/s, towards (0.30, 0) m) biases the flow, and the
# sum is scaled by 1.5 (0.15 m/s nominal). The bias moves the limit cycle by ~1.5 mm (RMS) from
# the circle: the contour error reports that offset, the field error converges as usual
# (the sum's geometry and nominal speed are the first term's, times the factor).
# Region: as in circle.yaml, 0.19-0.33 m from the shoulder, far from the singular q2 = 0
# and pi: sigma_min(J) stays above 0.1 m on the visited path, far above
# controller.damping.epsilon = 0.02 m.
# Gains as in circle.yaml (K_v = 5 N m; A = 300 1/s, A T = 0.3 at T = 1 ms).
# Start at rest at q0 = (0.33, 1.83) rad: the tip at (0.300, -0.102) m, 0.038 m outside the
# circle; filter at vartheta(0) = 0.
name: sum_scale
description: 2-link arm, 1.5 x (circle + weak attractor) composition, 0.15 m/s nominal
robot:
  name: paper_2link
  q0: [0.33, 1.83]
field:
  type: scale
  factor: 1.5
  field:
    type: sum
    fields:
      - type: circle
        center: [0.26, 0.0]
        radius: 0.07
        speed: 0.1
        approach_speed: 0.1
      - type: attractor
        target: [0.30, 0.0]
        gain: 0.2
        max_speed: 0.01
controller:
  Kv: 5.0
  A: 300.0
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 4.0
  control_period: 0.001
