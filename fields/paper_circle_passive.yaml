# Passive velocity field control (Li and Horowitz, IEEE T-RA 15(4), 1999) on the paper's
# Section 5 task: the two-link arm of Appendix B, the circle of radius 0.085 m at (0.26, 0) m,
# v0 = 0.65 m/s. The arm is augmented with a fictitious flywheel whose kinetic energy the
# law trades with the arm's (pvfc/controllers/passive.py); start at rest at q0 = (0.5, 1.2) rad,
# the tip at (0.382, -0.195) m, 0.145 m outside the circle, all the energy in the flywheel.
# Sampled at 1 kHz on the paper's position filter (A = 1000 1/s), as a real controller would.
# The gain is the baselines study's choice (benchmarks/bench_baselines.py, docs/controllers.md).
name: paper_circle_passive
description: Li-Horowitz PVFC on the paper's 2-link arm and circle, position filter, 1 kHz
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
  type: passive
  A: 1000.0
  params:
    gain: 10.0
    energy_factor: 2.0
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 3.0
  control_period: 0.001
