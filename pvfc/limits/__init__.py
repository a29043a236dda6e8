"""Limits of the control law: what the commanded joint velocity may ask of the arm.

One small base class (:class:`Limit`, ``limit.py``) and one file per limit; the controller asks
its limit for the effect on omega_d at one place (:meth:`pvfc.controller.VelocityFieldController.
resolve`), so adding a limit never touches the law.

- :class:`VelocityLimit` (``velocity_limit.py``): the joint speed limits of the URDF or the
  catalog, |omega_d,i| < omega_max,i, by a C^1 scaling s(q) in (0, 1] of omega_d that keeps its
  direction (the arm slows down along the path instead of leaving it).

Joint *position* limits enter the law as an opt-in null-space term of redundant arms
(``controller.joint_limit_gain``, see :class:`pvfc.controller.VelocityFieldController`).
"""

from pvfc.limits.exceptions import LimitError
from pvfc.limits.limit import Limit, Scaling
from pvfc.limits.velocity_limit import VelocityLimit

__all__ = ["Limit", "LimitError", "Scaling", "VelocityLimit"]
