# Timed tracking of the paper's circle (pvfc/controllers/tracking.py): the reference runs along
# the circle of radius 0.085 m at (0.26, 0) m at v0 = 0.65 m/s, by arc length from the circle's
# point nearest the start, and a computed-torque law (resolved acceleration) follows it: what a
# user picks without a velocity field. The two-link arm of Appendix B starts at rest at
# q0 = (0.5, 1.2) rad, the tip at (0.382, -0.195) m, 0.145 m outside the circle; the same
# model and position filter as the paper's law, sampled at 1 kHz. wn = 10 1/s is the baselines
# study's choice (benchmarks/bench_baselines.py); set controller.params.variant=pd_plus for the
# PD+ variant (the study chose wn = 40 1/s for it).
name: paper_circle_tracking
description: timed tracking (computed torque) of the paper's circle on its 2-link arm, 1 kHz
robot:
  name: paper_2link
  q0: [0.5, 1.2]
field:
  type: paper_circle
  center: [0.26, 0.0]
  radius: 0.085
  k0: 0.65
  v0: 0.65
  C: 50.0
  eps: 0.00075
controller:
  type: tracking
  A: 1000.0
  params:
    variant: computed_torque
    bandwidth: 10.0
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 3.0
  control_period: 0.001
