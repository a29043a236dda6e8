"""Exceptions of :mod:`pvfc.limits`."""

from pvfc.exceptions import ConfigError


class LimitError(ConfigError):
    """A limit was given values it cannot use (non-positive, wrong length); exit 2."""
