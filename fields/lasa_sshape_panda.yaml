# A field learned from demonstrations on a 3-D arm: the LASA handwriting shape "Sshape" in a
# vertical plane in front of the Franka Emika Panda (normal (1, 0, 0): the shape's first axis
# along world y, its second along world z), fitted by `pvfc learn --lasa Sshape` (the shipped fit
# pvfc/fields/learned/lasa_fits/Sshape.npz: GMR + quadratic Lyapunov correction, target globally
# asymptotically stable), scale 2.0 (~0.1 m: the start stays within 0.12 m of the target), end
# point at the target [0.45, -0.04, 0.32] m, replayed at speed_factor 2; off-plane offsets decay
# at normal_gain 5 1/s. Region: 0.55-0.62 m from the base, well inside the 0.85 m reach;
# sigma_min(J) ~0.27 m at the start, far above controller.damping.epsilon = 0.02 m. Gains as in
# panda_circle3d.yaml. Start at rest at q0 = [0.03, -0.378, 0.032, -2.269, 0.024, 1.952, 0.785]
# rad (IK from q_ref to the demonstrations' mean start point; the last joint at q_ref's 0.785);
# filter at vartheta(0) = 0.
name: lasa_sshape_panda
description: Panda 7-DOF, learned LASA "Sshape" field in a vertical plane, target [0.45, -0.04, 0.32] m
robot:
  name: panda
  task: xyz
  q0: [0.03, -0.378, 0.032, -2.269, 0.024, 1.952, 0.785]
field:
  type: learned
  lasa: Sshape
  target: [0.45, -0.04, 0.32]
  scale: 2.0
  normal: [1.0, 0.0, 0.0]
  speed_factor: 2.0
  normal_gain: 5.0
controller:
  Kv: [13.0, 39.0, 25.0, 24.0, 1.1, 1.4, 0.17]
  A: 300.0
  damping: {epsilon: 0.02, lambda_max: 0.02}
estimator:
  type: filter
simulation:
  mode: sampled
  duration: 5.0
  control_period: 0.001
