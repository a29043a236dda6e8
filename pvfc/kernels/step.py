"""The compiled controller step: Pinocchio's calls, and the fused kernels between them.

:class:`CompiledStep` is what :meth:`pvfc.controller.VelocityFieldController.step` calls when
the compiled path applies (``PVFC_NO_JIT`` unset, analytic J'^+; see :func:`compiled_step`). Per
step it makes the same Pinocchio calls as the NumPy path (frame Jacobian and placement, the
Jacobian's time variation along omega_d, RNEA or M, C, g) and three kernel calls
(:mod:`pvfc.kernels._lawk`): ``resolve`` (J, y, the field, G, omega_d), ``accelerate`` (xi,
omega_d*'), ``torque`` (19). A field or an estimator without a kernel (by declared capability,
:mod:`pvfc.kernels.programs`) runs its own Python method between the kernels. The outputs are
the same :class:`~pvfc.controller.StepOutput` as the NumPy path's, equal to rounding
(``tests/test_kernels.py``); its arrays are fresh each step (views of one new ``io`` array, the
kernels' output block, :func:`pvfc.kernels._lawk.io_layout`).

The step is one closure over its constants (:meth:`CompiledStep._make_call`; without the
branches of the rarer cases when every part has its kernel); the frame's placement is read
from a view of Pinocchio's own ``data.oMf[fid]`` that the Jacobian call updates in place, and
the caller's q is read in place (resolve keeps the copy the workspace holds). What the step
costs above Pinocchio's calls is measured by ``benchmarks/bench_step.py`` and
``bench_scaling.py``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

import pvfc.kernels._lawk as K
from pvfc.capabilities import own_method
from pvfc.exceptions import ControllerError, NonFiniteInputError
from pvfc.kernels._numba import entry
from pvfc.kernels.programs import EST_NONE, estimator_program, field_program
from pvfc.limits import velocity_limit as vl

__all__ = ["CompiledStep", "compiled_step"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_tuple_new = tuple.__new__
_empty = np.empty
_INF = math.inf
_f8 = np.float64
_f8d = np.dtype(np.float64)
_cfj = pin.computeFrameJacobian
_jjtv = pin.computeJointJacobiansTimeVariation
_gfjtv = pin.getFrameJacobianTimeVariation
_rnea = pin.rnea
_resolve, _accelerate, _torque = K.resolve, K.accelerate, K.torque


def compiled_step(ctrl: Any, output_type: type) -> CompiledStep | None:
    """The compiled step for a controller, or None where the NumPy path must run.

    The compiled path covers the analytic J'^+ (the default) with either torque path, every
    estimator and every field (those without a kernel run their Python methods inside it).
    The finite-difference J'^+ (a cross-check option) keeps the NumPy path.

    Args:
        ctrl: the (reset) :class:`~pvfc.controller.VelocityFieldController`.
        output_type: the step's output type (:class:`~pvfc.controller.StepOutput`).
    """
    if ctrl.jdot_pinv != "analytic" or not _stands_for(ctrl):
        return None
    return CompiledStep(ctrl, output_type)


#: the controller's attributes the kernels implement (this version's options and state)
KNOWN_ATTRIBUTES = frozenset({
    "robot", "field", "n", "m", "estimator", "Kv", "damping", "torque_path", "jdot_pinv",
    "F_v", "_use_friction", "torque_limit", "nullspace_gain", "posture", "_ws", "_ws_fd",
    "_q_shape", "_ready", "_compiled",
    # issue 12: the joint velocity limit and the null-space joint-limit avoidance (in the
    # kernels: resolve scales omega_d, accelerate applies the scaled command's derivative)
    "velocity_limit", "joint_limit_gain", "_z_gain", "_z_target",
    # issue 28: the Coulomb compensation F_c tanh(omega_d / eps) (in the torque kernel)
    "F_c", "coulomb_smoothing", "_use_coulomb",
})
#: the controller methods the kernels stand for (a subclass overriding one: NumPy path)
EVALUATIONS = ("resolve", "desired_acceleration", "torque", "_finish", "_check_q")


def _stands_for(ctrl: Any) -> bool:
    """Whether the kernels implement everything this controller does.

    False for a subclass that overrides one of :data:`EVALUATIONS`, and for a controller
    with an option the kernels do not know (an attribute outside :data:`KNOWN_ATTRIBUTES`
    that is set, e.g. a velocity-limit stage added to the NumPy law before its kernel stage
    exists): those run the NumPy path, never a kernel that ignores a part of the law.
    """
    if not all(own_method(ctrl, name, CONTROLLER) for name in EVALUATIONS):
        return False
    return all(key in KNOWN_ATTRIBUTES or _unset(value) or _wraps_api(ctrl, key, value)
               for key, value in vars(ctrl).items())


#: the class whose methods the kernels stand for (by name: pvfc.controller imports this module)
CONTROLLER = "pvfc.controller.VelocityFieldController"


def _wraps_api(ctrl: Any, key: str, value: Any) -> bool:
    """Whether an instance attribute wraps a public method outside the law (e.g. a spy on step).

    The kernels still implement the law then; a patched law method (:data:`EVALUATIONS`) does
    not qualify.
    """
    return (callable(value) and key not in EVALUATIONS and not key.startswith("_")
            and callable(getattr(type(ctrl), key, None)))


def _unset(value: Any) -> bool:
    """An option that is off: None, False, 0 or an empty container/array."""
    if value is None:
        return True
    if isinstance(value, np.ndarray):
        return value.size == 0
    try:
        return not value
    except (TypeError, ValueError):
        return False


def _placement(ws: Any, model: Any, data: Any, fid: int) -> tuple[Any, bool]:
    """A live view of the frame's placement in Pinocchio's data, and whether it is one.

    ``data.oMf[fid]`` stores the rotation (column-major) and then the translation: eigenpy's
    ``rotation`` and ``translation`` views of it, taken once, are read as one (12,) array that
    computeFrameJacobian updates in place. Where the memory is laid out otherwise or a binding
    copies, the step builds that array after each Jacobian call (live = False).
    """
    oMf = ws._oMf
    T, R = oMf.translation, oMf.rotation
    live = (not T.flags.owndata and not R.flags.owndata and R.flags.f_contiguous
            and T.strides == (8,) and T.ctypes.data == R.ctypes.data + 72)
    P = (np.lib.stride_tricks.as_strided(R.T.reshape(9), shape=(12,), strides=(8,),
                                         writeable=False) if live else _fresh_placement(oMf))
    q = np.array(ws._qp, dtype=np.float64)
    for dq in (0.1, 0.0):  # move the frame, then back to where it was
        _cfj(model, data, q + dq, fid, _LWA)
        live = live and np.array_equal(P, _fresh_placement(oMf))
    return (P if live else _fresh_placement(oMf)), live


def _fresh_placement(oMf: Any) -> np.ndarray:
    """The frame's placement (R column-major, then T [m]) as a new (12,) array."""
    return np.concatenate((oMf.rotation.ravel(order="F"), oMf.translation))


def _velocity_limit_params(ctrl: Any) -> np.ndarray | None:
    """(1 / omega_max, pass speeds) of the controller's velocity limit, or None (off)."""
    lim = ctrl.velocity_limit
    if lim is None:
        return None
    if (vl.P_NORM, vl.R_ONSET, vl.CEILING) != (K.P_NORM, K.R_ONSET, K.CEILING):
        raise RuntimeError("pvfc.kernels._lawk's velocity-limit constants differ from "
                           "pvfc.limits.velocity_limit's")
    return np.concatenate([np.asarray(lim.inv, dtype=float),
                           np.asarray(lim._pass, dtype=float)])


class CompiledStep:
    """The controller's step on the compiled kernels (built at each ``reset``).

    The controller's options (gains, limits, damping, posture) are read when it is built, at
    :meth:`~pvfc.controller.VelocityFieldController.reset`: change them between runs, then
    reset. Pinocchio's matrices are passed as they come (C-ordered in Pinocchio 3/4; another
    layout would only cost one more compiled specialisation).

    Args:
        ctrl: the :class:`~pvfc.controller.VelocityFieldController` (reset, so that its
            estimator holds the state at the first sample).
        output_type: the :class:`~pvfc.controller.StepOutput` type.
    """

    def __init__(self, ctrl: Any, output_type: type) -> None:
        StepOutput = output_type
        self._ctrl = ctrl
        robot = ctrl.robot
        n, m, ny = ctrl.n, ctrl.m, int(robot.ny)
        self.n, self.m, self.ny = n, m, ny
        ws = ctrl._ws
        self._ws = ws
        self._model, self._data, self._fid = ws._model, ws._data, ws._fid
        self._cmap = None if ws._identity else ws._cmap
        self._n1 = n == 1
        self._explicit = ctrl.torque_path == "explicit"
        rows = np.array(robot.task.rows, dtype=np.int64)
        self._rows = rows
        self._pose = robot.task.kind == "pose"
        # ---- which parts have kernels (declared capability)
        self.field_program = field_program(ctrl.field)
        est = ctrl.estimator
        eprog = None if est.needs_velocity else estimator_program(est)
        self._est = est
        self.estimator_code = EST_NONE if eprog is None else eprog[0]
        # ---- one array (pvfc.kernels._lawk): the int block, then cf (damping, k_N, posture,
        # K_v, F_v, limits, estimator, field), then the work
        nprog = 0 if self.field_program is None else self.field_program.prog.size
        nci = K.I_ROWS + m + nprog
        cf: list[float] = [0.0] * nci + [float(ctrl.damping[0]), float(ctrl.damping[1])]
        cf += [0.0] * 6
        off: dict[str, int] = {}

        def put(name: str, values: Any) -> None:
            off[name] = len(cf)
            cf.extend(float(x) for x in np.ravel(values))

        zg = ctrl._z_gain
        put("post", np.zeros(n) if zg is None else ctrl._z_target)
        put("kz", np.zeros(n) if zg is None else zg)
        vlim = _velocity_limit_params(ctrl)
        put("vlim", np.zeros(2 * n) if vlim is None else vlim)
        put("kv", ctrl.Kv)
        put("fv", ctrl.F_v)
        put("fc", np.concatenate([ctrl.F_c, [ctrl.coulomb_smoothing]]))
        put("lim", np.zeros(n) if ctrl.torque_limit is None else ctrl.torque_limit)
        put("epar", np.zeros(0) if eprog is None else eprog[1])
        put("fpar", np.zeros(0) if self.field_program is None else self.field_program.par)
        cf_arr = np.array(cf, dtype=np.float64)
        if self.field_program is not None:
            prog = self.field_program.prog.copy()
            prog[:, 1] += off["fpar"]
        else:
            prog = np.zeros((0, 5), dtype=np.int64)
        # ---- work layout
        w = 8
        lay: dict[str, int] = {}
        for name, size in (("J", m * n), ("G", m * m), ("u", m), ("Jv", m * m), ("um", m),
                           ("w0", n), ("z", n), ("Jd", m * n), ("V", m * m), ("S", 3 * m + n),
                           ("X", K.scratch_size(n, m)), ("wf", 2 * n), ("q", n),
                           ("th", n), ("io", m + ny + 4 * n)):
            lay[name] = w
            w += size
        lay["est"] = w
        est_state = np.zeros(0) if eprog is None else eprog[2]
        c0 = cf_arr.size
        buf = np.zeros(c0 + w + est_state.size)
        buf[nci:c0] = cf_arr[nci:]
        buf[c0 + w :] = est_state
        self._buf = buf
        self._work = work = buf[c0:]
        self._est_view = work[w:]
        self._Jv_view = work[lay["Jv"] : lay["Jv"] + m * m].reshape(m, m)
        self._wf_view = work[lay["wf"] : lay["wf"] + n]  # omega_d before the velocity limit
        self._q_view = work[lay["q"] : lay["q"] + n]  # the step's q (resolve writes it)
        # ---- the int block (buf's first nci entries, integers held as floats), the field
        # program's rows last
        ci = buf[:nci]
        ci[K.I_CFLEN] = c0
        ci[K.I_CF0] = K.I_ROWS + m + nprog
        ci[K.I_PROG] = K.I_ROWS + m
        ci[K.I_NPROG] = prog.shape[0]
        ci[K.I_ROWS + m :] = prog.ravel()
        ci[K.I_N], ci[K.I_M], ci[K.I_NY] = n, m, ny
        ci[K.I_POSE] = int(self._pose)
        ci[K.I_POSTURE] = int(zg is not None)
        ci[K.I_EST] = self.estimator_code
        ci[K.I_FIELD] = int(self.field_program is not None)
        ci[K.I_LIMIT] = int(vlim is not None)
        ci[K.I_FRICTION] = int(ctrl._use_friction)
        ci[K.I_COULOMB], ci[K.I_FC] = int(ctrl._use_coulomb), off["fc"]
        ci[K.I_SATURATE] = int(ctrl.torque_limit is not None)
        ci[K.I_KV], ci[K.I_FV], ci[K.I_LIM] = off["kv"], off["fv"], off["lim"]
        ci[K.I_EPAR], ci[K.I_POST] = off["epar"], off["post"]
        ci[K.I_KZ], ci[K.I_VLIM] = off["kz"], off["vlim"]
        for key, name in ((K.I_WJ, "J"), (K.I_WG, "G"), (K.I_WU, "u"), (K.I_WJV, "Jv"),
                          (K.I_WUM, "um"), (K.I_WW0, "w0"), (K.I_WZ, "z"), (K.I_WJD, "Jd"),
                          (K.I_WV, "V"), (K.I_WS, "S"), (K.I_WEST, "est"), (K.I_WWF, "wf"),
                          (K.I_WX, "X"), (K.I_WQ, "q"), (K.I_WTH, "th"), (K.I_WIO, "io")):
            ci[key] = lay[name]
        ci[K.I_ROWS : K.I_ROWS + m] = rows
        self._ci = ci
        if self.estimator_code != EST_NONE:
            est._kernel_owner = self
        io = K.io_layout(n, m, ny)
        self.io_slices = io
        self.io_width = io["tau"].stop
        # the work's io block: omega_d and omega_d*' for Pinocchio's calls, v and xi for a
        # Python field or estimator (the step's outputs are views of torque's fresh copy)
        block = work[lay["io"] : lay["io"] + self.io_width]
        self._wd_view, self._acc_view = block[io["omega_d"]], block[io["omega_d_dot"]]
        self._v_view, self._xi_view = block[io["v"]], block[io["xi"]]
        # the frame's placement: Pinocchio's views of data.oMf[fid] (live: computeFrameJacobian
        # updates them in place), or fresh ones per call where a binding copies
        self._P, self._live = _placement(ws, self._model, self._data, self._fid)
        self.resolve, self.accelerate, self.torque = self._entries()
        self._ctx = (n, m, ny, ci, buf, ws, self._model, self._data, self._fid, self._cmap,
                     self._n1, est, self.estimator_code, self.field_program is None, (n,),
                     self._explicit, work, StepOutput,
                     self._wf_view if vlim is not None else None, self.io_width,
                     (io["v"], io["y"], io["omega_d"], io["omega_d_dot"], io["xi"], io["tau"]),
                     (self.resolve, self.accelerate, self.torque), ws._oMf)
        self.call = self._make_call()

    def placement(self) -> np.ndarray:
        """The frame's placement after the last Jacobian call: (12,), R column-major, T [m]."""
        return self._P if self._live else _fresh_placement(self._ws._oMf)

    def _entries(self) -> tuple[Any, Any, Any]:
        """The kernels' entry points (:func:`pvfc.kernels.entry`) for this step's argument types.

        Sampled once: the step's own arrays (``buf``, a q copy, a fresh ``io``) and what
        Pinocchio's calls return here (the same functions return the same types every call).
        """
        ws, model, data, fid, n = self._ws, self._model, self._data, self._fid, self.n
        qp = np.array(ws._qp, dtype=np.float64)
        J6 = _cfj(model, data, qp, fid, _LWA)
        P = self.placement()
        _jjtv(model, data, qp, np.zeros(model.nv))
        Jd6 = _gfjtv(model, data, fid, _LWA)
        if self._n1:
            J6, Jd6 = J6.reshape(6, 1), Jd6.reshape(6, 1)
        # q: any 1-D float64 array (layout 'A': the caller's strided views are read in place)
        q, io = np.zeros(2 * n)[::2], np.zeros(self.io_width)
        tau_ff = (np.zeros(n) @ np.eye(n) if self._explicit
                  else _rnea(model, data, qp, np.zeros(model.nv), np.zeros(model.nv)))
        buf = self._buf
        return (entry(_resolve, buf, q, J6, P), entry(_accelerate, buf, Jd6, 0.0),
                entry(_torque, buf, tau_ff, io))

    def _make_call(self) -> Any:
        """The step as one closure over its constants (see :meth:`__call__`)."""
        (n, m, ny, ci, buf, ws, model, data, fid, cmap, n1, est, est_code, pyfield, shape,
         explicit, work, out_type, wfree, width, (sv, sy, swd, sacc, sxi, stau),
         (resolve, accelerate, torque), oMf) = self._ctx
        P, live = self._P, self._live
        wd, acc, v_in, xi_in = self._wd_view, self._acc_view, self._v_view, self._xi_view
        wj = wd if wfree is None else wfree
        check_q = self._ctrl._check_q
        owner = self
        python_est = not est_code
        if cmap is None and not (n1 or pyfield or python_est or explicit) and live:
            # the usual case (every part has its kernel): the same step without the branches
            qv = self._q_view  # resolve copies q there: the workspace's q from now on
            qv[:] = ws._qp
            ws._qp = qv

            def lean(q: Any, dt: float, qdot: Any = None) -> Any:
                # q itself (any float64 vector: resolve takes any layout) is read by this
                # step's calls only; what outlives the step is resolve's copy
                if type(q) is not np.ndarray or q.dtype is not _f8d or q.shape != shape:
                    q = check_q(q)
                J6 = _cfj(model, data, q, fid, _LWA)
                st = resolve(buf, q, J6, P)
                if st:
                    owner._resolve_failed(st, q, J6)
                if not 0.0 <= dt < _INF:
                    raise NonFiniteInputError(f"dt must be finite and >= 0 [s]; got {dt}")
                if est._kernel_owner is not owner:
                    owner._claim_estimator()
                _jjtv(model, data, q, wj)
                accelerate(buf, _gfjtv(model, data, fid, _LWA), dt)
                tau_ff = _rnea(model, data, q, wd, acc)
                io = _empty(width)  # v | y | omega_d | omega_d*' | xi | tau: outputs are views
                sat, sigma, lam2, scale = torque(buf, tau_ff, io)
                if sat < 0.0:
                    raise owner.torque_error(io[stau], q)
                return _tuple_new(out_type, (io[stau], io[swd], io[sacc], io[sv], io[sy],
                                             io[sxi], tau_ff, sat == 1.0, sigma, lam2, scale))

            return lean

        def call(q: Any, dt: float, qdot: Any = None) -> Any:
            if type(q) is not np.ndarray or q.dtype is not _f8d or q.shape != shape:
                q = check_q(q)
            q = q.copy()  # the workspace keeps it (ws._qp)
            if cmap is None:
                ws._qp = qp = q
            else:
                qp = ws._qp
                cmap.to_config(q, out=qp)
            J6 = _cfj(model, data, qp, fid, _LWA)
            if n1:
                J6 = J6.reshape(6, 1)
            if pyfield:
                owner._python_field(v_in)
            # the frame's placement, updated by computeFrameJacobian
            st = resolve(buf, q, J6, P if live else _fresh_placement(oMf))
            if st:
                owner._resolve_failed(st, q, J6)
            if not 0.0 <= dt < _INF:
                raise NonFiniteInputError(f"dt must be finite and >= 0 [s]; got {dt}")
            if python_est:
                xi_in[:] = est.update(q, wd.copy(), dt, qdot)
            elif est._kernel_owner is not owner:
                owner._claim_estimator()
            # J'(q, omega_d); with the velocity limit on, along the unscaled omega_d that
            # resolve keeps in wfree (equal to omega_d while the limit does not act; the
            # derivative of the scaled command is formed from it in accelerate)
            _jjtv(model, data, qp, wj)
            Jd6 = _gfjtv(model, data, fid, _LWA)
            if n1:
                Jd6 = Jd6.reshape(6, 1)
            accelerate(buf, Jd6, dt)
            if explicit:
                tau_ff = ws.mass() @ acc + ws.coriolis(wd) @ wd + ws.gravity()
            else:
                tau_ff = _rnea(model, data, qp, wd, acc)
            io = _empty(width)
            sat, sigma, lam2, scale = torque(buf, tau_ff, io)
            if sat < 0.0:
                raise owner.torque_error(io[stau], q)
            return _tuple_new(out_type, (io[stau], io[swd], io[sacc], io[sv], io[sy], io[sxi],
                                         tau_ff, sat == 1.0, sigma, lam2, scale))

        return call

    # ------------------------------------------------------------------ estimator state
    def release_estimator(self, est: Any) -> None:
        """Hand the estimator's state back to the Python object (it is updated in Python next)."""
        est._kernel_import(self._est_view.copy())

    def _claim_estimator(self) -> None:
        """Take the estimator's state from the Python object (it ran in Python meanwhile)."""
        code, _, state = estimator_program(self._est)  # type: ignore[misc]
        self._est_view[:] = state
        self._work[K.W_TANH] = 0.0  # the cached tanh(xi) is of the state before
        self._est._kernel_owner = self

    # ------------------------------------------------------------------ the step
    def __call__(self, q: Any, dt: float, qdot: Any = None) -> Any:
        """One control period (see :meth:`VelocityFieldController.step`).

        The controller calls :attr:`call`, the same closure, directly.
        """
        return self.call(q, dt, qdot)

    @staticmethod
    def torque_error(tau: np.ndarray, q: np.ndarray) -> ControllerError:
        """The error of a torque that is not finite, tau [N m] at q [rad]."""
        return ControllerError(
            f"the torque is not finite ({tau.tolist()}) at q = {q.tolist()}: check the field "
            "and the robot model near this configuration"
        )

    def _task_y(self) -> np.ndarray:
        P = self.placement()
        if self._pose:
            return np.concatenate((P[9:], P[:9].reshape(3, 3).T.ravel()))
        return P[9 + self._rows]

    def _python_field(self, v: np.ndarray) -> None:
        """A field without a kernel: its own ``velocity_and_jacobian`` at y, into v and work."""
        vv, Jv = self._ctrl.field.velocity_and_jacobian(self._task_y())
        v[:] = vv
        self._Jv_view[...] = Jv

    def _resolve_failed(self, st: int, q, J6) -> None:
        """A kernel status: re-run the reference part, which raises the typed error."""
        if st == 3:
            self._ctrl._check_q(q)  # raises NonFiniteInputError
        if st == 2:
            self._ctrl.resolve(q)  # raises SingularityError
        if st >= 10:  # the field: the reference raises FieldDomainError where undefined
            self._python_field(self._v_view)
            ci = self._ci
            ci[K.I_FIELD] = 0
            try:
                st = K.resolve(self._buf, q, J6, self.placement())
            finally:
                ci[K.I_FIELD] = 1
            if st == 0:
                return
            if st == 2:
                self._ctrl.resolve(q)
        raise ControllerError(f"internal: compiled resolve returned status {st} at q = "
                              f"{q.tolist()}")
