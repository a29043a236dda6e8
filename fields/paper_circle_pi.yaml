# A model-free proportional-integral velocity field law (pvfc/controllers/pi.py) on the paper's
# Section 5 task: the two-link arm of Appendix B, the circle of radius 0.085 m at (0.26, 0) m,
# v0 = 0.65 m/s. tau = K_p xi + K_i integral(xi) dt with xi = omega_d - vartheta from the
# paper's position filter: no inertia, Coriolis, gravity or friction model in the loop (the
# integral takes the gravity load). Start at rest at q0 = (0.5, 1.2) rad, the tip at
# (0.382, -0.195) m, 0.145 m outside the circle. Sampled at 1 kHz; the gains are the baselines
# study's choice (benchmarks/bench_baselines.py), K_p = wb M_ii(q0), K_i = K_p wb / 4.
name: paper_circle_pi
description: model-free PI velocity field law on the paper's 2-link arm and circle, 1 kHz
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
  type: pi
  A: 1000.0
  params:
    bandwidth: 200.0
    gravity: false
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 3.0
  control_period: 0.001
