# A field learned from demonstrations on the paper's arm: the LASA handwriting shape "CShape" (7
# demonstrations, Khansari-Zadeh & Billard 2011), fitted by `pvfc learn --lasa CShape` (the
# shipped fit pvfc/fields/learned/lasa_fits/CShape.npz: GMR + quadratic Lyapunov correction, so
# the target is globally asymptotically stable) and placed in the arm's plane: scale 2 (the ~0.05
# m shape becomes ~0.1 m), its end point at the target [0.30, -0.08] m, replayed at speed_factor 2
# (twice the demonstrated speed; nominal speed = the demos' median speed). The demonstrations stay
# 0.21-0.31 m from the shoulder, inside the band 0.17-0.35 m that keeps the elbow far from the
# singular q2 = 0 and pi (sigma_min(J) >= 0.17 m >> epsilon 0.02 m). Gains as in attractor.yaml
# (K_v = 5 N m, A = 300 1/s, sampled at 1 kHz). Start at rest at q0 = [0.613, 1.901] rad: the tip
# at the demonstrations' mean start point; filter at vartheta(0) = 0. The run converges to the
# target (distance -> 0).
name: lasa_cshape_2link
description: 2-link arm, learned LASA "CShape" field (stable GMR), target [0.30, -0.08] m
robot:
  name: paper_2link
  q0: [0.613, 1.901]
field:
  type: learned
  lasa: CShape
  target: [0.30, -0.08]
  scale: 2.0
  angle: 0.0
  speed_factor: 2.0
controller:
  Kv: 5.0
  A: 300.0
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 6.0
  control_period: 0.001
