# Single-line mutants of benchmarks/bench_mutation.py (issue 29).
#
# Each: id; module (the table's row); file; original (text that must occur exactly once in the
# file); replacement; tests (the module's test files or node ids, run with -x -n 0); kernel
# (true: the mutant is in a compiled kernel, run with the kernels on; default false:
# PVFC_NO_JIT=1); survivor (true: one of the 10 that survived the outside review); tiny (true:
# in the --tiny run, on tiny_tests if given); equivalent (a reason, for a mutant that changes no behaviour).
mutants:
# ---------------------------------------------------------------- Kalman (estimators/kalman.py)
- id: kalman-q11
  module: kalman
  file: pvfc/estimators/kalman.py
  original: "[T**5 / 20.0, T**4 / 8.0, T**3 / 6.0],"
  replacement: "[T**5 / 10.0, T**4 / 8.0, T**3 / 6.0],"
  tests: &kalman [tests/test_oracles_estimators.py, tests/test_estimators_new.py]
  survivor: true
- id: kalman-p0-accel
  module: kalman
  file: pvfc/estimators/kalman.py
  original: "self._P[:, 2, 2] = 1.0e4"
  replacement: "self._P[:, 2, 2] = 1.0e8"
  tests: *kalman
  survivor: true
- id: kalman-q12
  module: kalman
  file: pvfc/estimators/kalman.py
  original: "[T**4 / 8.0, T**3 / 3.0, T**2 / 2.0],"
  replacement: "[T**4 / 8.0, T**3 / 2.0, T**2 / 2.0],"
  tests: *kalman
- id: kalman-f-accel
  module: kalman
  file: pvfc/estimators/kalman.py
  original: "F = np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])"
  replacement: "F = np.array([[1.0, T, T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])"
  tests: *kalman
- id: kalman-p0-velocity
  module: kalman
  file: pvfc/estimators/kalman.py
  original: "self._P[:, 1, 1] = 1.0"
  replacement: "self._P[:, 1, 1] = 100.0"
  tests: *kalman
- id: kalman-gain-denominator
  module: kalman
  file: pvfc/estimators/kalman.py
  original: "np.divide(P[:, :, 0], (P[:, 0, 0] + self.R)[:, None], out=K)"
  replacement: "np.divide(P[:, :, 0], (P[:, 0, 0] + 2 * self.R)[:, None], out=K)"
  tests: *kalman
- id: kalman-steady-gain
  module: kalman
  file: pvfc/estimators/kalman.py
  original: "K = P[:, 0] / (P[0, 0] + R)"
  replacement: "K = P[:, 0] / (P[0, 0] + 2 * R)"
  tests: *kalman
# ------------------------------------------------- adaptive window (estimators/adaptive_window.py)
- id: foaw-end-slope-sign
  module: adaptive_window
  file: pvfc/estimators/adaptive_window.py
  original: "np.negative(self._theta, out=self._theta)"
  replacement: "np.positive(self._theta, out=self._theta)"
  tests: &foaw [tests/test_oracles_estimators.py, tests/test_estimators_new.py]
  survivor: true
- id: foaw-best-band-x10
  module: adaptive_window
  file: pvfc/estimators/adaptive_window.py
  original: "self._band_b = np.broadcast_to(self.band, (M, M + 1, n)).copy()"
  replacement: "self._band_b = np.broadcast_to(10 * self.band, (M, M + 1, n)).copy()"
  tests: *foaw
  survivor: true
- id: foaw-best-mask
  module: adaptive_window
  file: pvfc/estimators/adaptive_window.py
  original: "(jj <= m)[:, :, None]"
  replacement: "(jj < m)[:, :, None]"
  tests: *foaw
  survivor: true
- id: foaw-end-band-x10
  module: adaptive_window
  file: pvfc/estimators/adaptive_window.py
  original: "self._band3 = np.broadcast_to(self.band, (M, M, n)).copy()"
  replacement: "self._band3 = np.broadcast_to(10 * self.band, (M, M, n)).copy()"
  tests: *foaw
- id: foaw-end-mask
  module: adaptive_window
  file: pvfc/estimators/adaptive_window.py
  original: "self._mask = np.broadcast_to((j < m)[:, :, None], (M, M, n)).copy()"
  replacement: "self._mask = np.broadcast_to((j <= m)[:, :, None], (M, M, n)).copy()"
  tests: *foaw
- id: foaw-end-chord
  module: adaptive_window
  file: pvfc/estimators/adaptive_window.py
  original: "self._R = np.where(j < m, j / m, 0.0)[:, :, None]"
  replacement: "self._R = np.where(j < m, j / (m + 1), 0.0)[:, :, None]"
  tests: *foaw
- id: foaw-shorter-window-fails
  module: adaptive_window
  file: pvfc/estimators/adaptive_window.py
  original: "np.logical_or.accumulate(fail, axis=0, out=fail)  # ... or a shorter one did"
  replacement: "pass"
  tests: *foaw
# ------------------------------------------------------ velocity limit (limits/velocity_limit.py)
- id: vlimit-pass-ratio
  module: velocity_limit
  file: pvfc/limits/velocity_limit.py
  original: "self.pass_ratio = R_ONSET / k ** (1.0 / P_NORM) if k else math.inf"
  replacement: "self.pass_ratio = R_ONSET if k else math.inf"
  tests: &vlimit [tests/test_oracles_limits.py, tests/test_limits.py]
  survivor: true
  tiny: true
  tiny_tests: &vlimit_tiny [tests/test_oracles_limits.py]
- id: vlimit-ceiling
  module: velocity_limit
  file: pvfc/limits/velocity_limit.py
  original: "CEILING = 0.95"
  replacement: "CEILING = 0.9"
  tests: *vlimit
  tiny: true
  tiny_tests: *vlimit_tiny
- id: vlimit-onset
  module: velocity_limit
  file: pvfc/limits/velocity_limit.py
  original: "        if r <= R_ONSET:\n            return _UNSCALED"
  replacement: "        if r <= R_ONSET + 0.05:\n            return _UNSCALED"
  tests: *vlimit
- id: vlimit-dsigma
  module: velocity_limit
  file: pvfc/limits/velocity_limit.py
  original: "dsig = 1.0 - th * th"
  replacement: "dsig = 1.0 - th"
  tests: *vlimit
- id: vlimit-dr
  module: velocity_limit
  file: pvfc/limits/velocity_limit.py
  original: "return r, ((mx / r) ** (P_NORM - 1)) * xp * self.inv"
  replacement: "return r, ((mx / r) ** P_NORM) * xp * self.inv"
  tests: *vlimit
# ---------------------------------------------------------------------------- verdict (verdict.py)
- id: verdict-fraction-x10
  module: verdict
  file: pvfc/verdict.py
  original: "CONVERGENCE_FRACTION = 0.05"
  replacement: "CONVERGENCE_FRACTION = 0.5"
  tests: &verdict [tests/test_verdict_constants.py, tests/test_verdict.py,
                   tests/test_verdict_truth.py]
  survivor: true
- id: verdict-window-5s
  module: verdict
  file: pvfc/verdict.py
  original: "DEFAULT_WINDOW = 0.5"
  replacement: "DEFAULT_WINDOW = 5.0"
  tests: *verdict
  survivor: true
- id: verdict-contour-100pc
  module: verdict
  file: pvfc/verdict.py
  original: "CONTOUR_TOLERANCE_FRACTION = 0.1"
  replacement: "CONTOUR_TOLERANCE_FRACTION = 1.0"
  tests: *verdict
  survivor: true
- id: verdict-floor-factor
  module: verdict
  file: pvfc/verdict.py
  original: "FLOOR_FACTOR = 0.5"
  replacement: "FLOOR_FACTOR = 1.0"
  tests: *verdict
- id: verdict-half-duration
  module: verdict
  file: pvfc/verdict.py
  original: "and conv_time <= 0.5 * duration"
  replacement: "and conv_time <= 1.0 * duration"
  tests: *verdict
- id: verdict-outlier-clock
  module: verdict
  file: pvfc/verdict.py
  original: "cand = np.nonzero(ok & (e[: last_full + 1] < threshold))[0]"
  replacement: "cand = np.nonzero(ok)[0]"
  tests: *verdict
# -------------------------------------------- the core law, NumPy reference (controller.py, dls.py)
- id: law-tanh
  module: law (NumPy)
  file: pvfc/controller.py
  original: "        tau = np.tanh(xi)\n        tau *= self.Kv"
  replacement: "        tau = xi.copy()\n        tau *= self.Kv"
  tests: &law [tests/test_controller.py]
- id: law-kv
  module: law (NumPy)
  file: pvfc/controller.py
  original: "        tau *= self.Kv\n        tau += tau_ff"
  replacement: "        tau *= 0.5 * self.Kv\n        tau += tau_ff"
  tests: *law
- id: law-feedforward-sign
  module: law (NumPy)
  file: pvfc/controller.py
  original: "        tau *= self.Kv\n        tau += tau_ff"
  replacement: "        tau *= self.Kv\n        tau -= tau_ff"
  tests: *law
- id: law-viscous-sign
  module: law (NumPy)
  file: pvfc/controller.py
  original: "            tau += self.F_v * wd\n"
  replacement: "            tau -= self.F_v * wd\n"
  tests: *law
- id: law-coulomb
  module: law (NumPy)
  file: pvfc/controller.py
  original: "            tau += self.F_c * np.tanh(wd / self.coulomb_smoothing)"
  replacement: "            tau += self.F_c * np.tanh(wd * self.coulomb_smoothing)"
  tests: [tests/test_controller.py,
          tests/test_dynamics.py::test_coulomb_compensation_is_f_c_tanh_omega_d_over_eps_in_numpy_and_kernel]
- id: law-null-space
  module: law (NumPy)
  file: pvfc/controller.py
  original: "omega_d = omega_d + z - J.T @ (G @ (J @ z))"
  replacement: "omega_d = omega_d + z"
  tests: *law
- id: law-accel-task-velocity
  module: law (NumPy)
  file: pvfc/controller.py
  original: "        ydot_d = J @ wd\n"
  replacement: "        ydot_d = 0.5 * (J @ wd)\n"
  tests: *law
- id: dls-gram
  module: law (NumPy)
  file: pvfc/dls.py
  original: "G = (U * (1.0 / (w + lam2))) @ U.T"
  replacement: "G = (U * (1.0 / (w + 2 * lam2))) @ U.T"
  tests: [tests/test_controller.py, tests/test_dls.py]
# ------------------------------------------------- the core law, compiled kernels (kernels/_lawk.py)
- id: kernel-torque-feedforward
  module: law (kernels)
  file: pvfc/kernels/_lawk.py
  original: "t = th * buf[kv + i] + tau_ff[i]"
  replacement: "t = th * buf[kv + i] - tau_ff[i]"
  tests: &kernels
    - tests/test_kernels.py::test_compiled_step_equals_numpy_step_for_every_estimator
    - tests/test_kernels.py::test_compiled_step_options_equal_numpy_step
    - tests/test_kernels.py::test_compiled_step_with_the_velocity_limit_binding_equals_numpy
    - tests/test_dynamics.py::test_coulomb_compensation_is_f_c_tanh_omega_d_over_eps_in_numpy_and_kernel
  kernel: true
- id: kernel-torque-tanh
  module: law (kernels)
  file: pvfc/kernels/_lawk.py
  original: "th = buf[oth + i] if known else math.tanh(buf[oxi + i])"
  replacement: "th = buf[oth + i] if known else buf[oxi + i]"
  tests: *kernels
  kernel: true
- id: kernel-viscous-sign
  module: law (kernels)
  file: pvfc/kernels/_lawk.py
  original: "t += buf[fv + i] * buf[owd + i]"
  replacement: "t -= buf[fv + i] * buf[owd + i]"
  tests: *kernels
  kernel: true
- id: kernel-coulomb
  module: law (kernels)
  file: pvfc/kernels/_lawk.py
  original: "t += buf[fc + i] * math.tanh(buf[owd + i] / eps)"
  replacement: "t += buf[fc + i] * math.tanh(buf[owd + i] * eps)"
  tests: *kernels
  kernel: true
- id: kernel-velocity-limit-dsigma
  module: law (kernels)
  file: pvfc/kernels/_lawk.py
  original: "    dsig = 1.0 - th * th\n    c = (dsig * r - sig) / (r * r)"
  replacement: "    dsig = 1.0 - th\n    c = (dsig * r - sig) / (r * r)"
  tests: *kernels
  kernel: true
# ------------------------------------------------------------------ automatic gains (auto.py)
- id: auto-kt-guard
  module: auto
  file: pvfc/auto.py
  original: "Kv = np.minimum(Kv, KT_OVER_M * M / period)"
  replacement: "Kv = Kv.copy()"
  tests: &auto [tests/test_auto_oracles.py, tests/test_verdict.py, tests/test_inspect.py]
  survivor: true
- id: auto-mu-bound
  module: auto
  file: pvfc/auto.py
  original: "MU_BOUND = MU_STABLE / (1.0 + MU_MARGIN)"
  replacement: "MU_BOUND = 100.0"
  tests: *auto
- id: auto-kappa
  module: auto
  file: pvfc/auto.py
  original: "KAPPA = 25.0"
  replacement: "KAPPA = 50.0"
  tests: *auto
- id: auto-inertia-floor
  module: auto
  file: pvfc/auto.py
  original: "INERTIA_FLOOR = 0.01"
  replacement: "INERTIA_FLOOR = 0.1"
  tests: *auto
