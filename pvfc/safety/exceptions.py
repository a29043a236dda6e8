"""Errors of the safety layer."""

from pvfc.exceptions import ConfigError


class SafetyConfigError(ConfigError):
    """A safety element's parameter is out of range (message names the ``safety.*`` key)."""
