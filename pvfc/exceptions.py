"""Exceptions raised by pvfc.

Every error pvfc raises on bad input derives from :class:`PvfcError`, so a caller (the CLI in
particular) can catch one type. Messages say *what* is wrong, *where* (YAML path, frame name,
joint name, parameter) and *what would be valid*.
"""

from __future__ import annotations


class PvfcError(Exception):
    """Base class of every error raised by pvfc."""


class MissingDependencyError(PvfcError, ImportError):
    """An optional package that a feature needs is not installed (the message says how)."""


# --- configuration -------------------------------------------------------------------------
class ConfigError(PvfcError):
    """A scenario (YAML or mapping) is malformed, has unknown keys, wrong types or ranges."""


# --- robot layer ---------------------------------------------------------------------------
class RobotError(PvfcError):
    """Problem loading or querying a robot model."""


class URDFNotFoundError(RobotError):
    """The URDF file (or a mesh package directory) does not exist."""


class URDFParseError(RobotError):
    """The URDF file is not valid XML or not a valid URDF."""


class UnknownRobotError(RobotError):
    """A catalog name that is not in the catalog."""


class UnknownFrameError(RobotError):
    """An end-effector frame name that the model does not have."""


class UnknownJointError(RobotError):
    """A joint name (e.g. in ``lock_joints``) that the model does not have."""


class FloatingBaseError(RobotError):
    """The model has a floating base; pvfc controls fixed-base arms only."""


class UncontrollableModelError(RobotError):
    """The model fails the controllable-model check (massless link, unphysical inertia, M singular).

    See :func:`pvfc.robot.checks.check_controllable` and ``shared/DESIGN.md``.
    """


class DynamicsFileError(RobotError):
    """A dynamics file (``robot.dynamics``, written by ``pvfc identify``) that cannot be used."""


class IdentificationError(PvfcError):
    """``pvfc identify`` cannot run or fit (an excitation that does not fit, too few data)."""


class TaskSpecError(RobotError):
    """Task coordinates that do not exist or do not fit the robot (axes, dimension)."""


# --- fields --------------------------------------------------------------------------------
class FieldError(PvfcError):
    """Problem building or evaluating a velocity field."""


class UnknownFieldTypeError(FieldError):
    """A ``field.type`` that is not registered."""


class FieldParameterError(FieldError):
    """A field parameter out of its valid range (e.g. radius <= 0) or of the wrong shape."""


class FieldDomainError(FieldError):
    """The field is undefined at the queried point (e.g. the circle's centre, where grad f = 0)."""


class UserFieldError(FieldError):
    """A ``type: python`` field whose ``module:callable`` cannot be imported or misbehaves."""


class DemonstrationError(FieldError):
    """Demonstrations that cannot be learned from: a missing, oversized or malformed file.

    Also an unknown LASA shape, or the LASA data package missing (see
    :mod:`pvfc.fields.learned.demos`).
    """


class FittedFieldFileError(FieldParameterError):
    """A fitted learned-field file (``.npz``) that is missing, oversized, a pickle or malformed."""


# --- controller ----------------------------------------------------------------------------
class ControllerError(PvfcError):
    """Problem configuring or stepping the controller."""


class InvalidGainError(ControllerError):
    """A gain that is not positive (definite), not finite, or of the wrong shape."""


class ShapeError(ControllerError):
    """An array argument with the wrong shape."""


class NonFiniteInputError(ControllerError):
    """A NaN or infinite value where a finite measurement is required."""


class SingularityError(ControllerError):
    """The Jacobian is singular and damping is disabled, so J^+ does not exist."""


class NotResetError(ControllerError):
    """``step`` was called before ``reset``."""


class FieldInputShapeError(FieldError, ShapeError):
    """A task position ``y`` given to a field has the wrong shape.

    It is both a :class:`~pvfc.exceptions.FieldError` and a
    :class:`~pvfc.exceptions.ShapeError`, so either can catch it.
    """


class NonFiniteFieldInputError(FieldDomainError, NonFiniteInputError):
    """A task position ``y`` given to a field holds NaN or infinity.

    It is both a :class:`~pvfc.exceptions.FieldDomainError` and a
    :class:`~pvfc.exceptions.NonFiniteInputError`.
    """


class FieldRegionError(PvfcError):
    """The field's curve does not fit the robot: out of reach, or only through singularities."""


class UnreachableRegionError(FieldRegionError):
    """A point of the desired curve is outside the arm's reachable workspace."""


class SingularRegionError(FieldRegionError):
    """The desired curve can be reached only through singular configurations."""


# --- simulation ----------------------------------------------------------------------------
class SimulationError(PvfcError):
    """Problem setting up a simulation."""


class DivergenceError(SimulationError):
    """A closed-loop run diverged; ``result`` holds what was computed up to the blow-up."""

    def __init__(self, message: str, result: object | None = None) -> None:
        super().__init__(message)
        self.result = result


class SweepError(PvfcError):
    """Problem setting up a parameter sweep (grid syntax, keys, output file)."""


# --- visualisation -------------------------------------------------------------------------
class VizError(PvfcError):
    """Plots or the animation cannot be produced.

    E.g. an inconsistent :class:`~pvfc.result.Result`, an unusable robot model, a missing
    browser, an output file that cannot be written.
    """
