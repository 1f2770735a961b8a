"""The exceptions slidemap raises.

Every error of a run is a :class:`Error`; its message is the command line's
one-line message, with each setting named by its keyword (``window``,
``set['fs']``) where the command line names its flag.
"""

__all__ = ["Error", "SettingError", "BackendError", "IntegrationError", "DataError"]


class Error(Exception):
    """Any error of a slidemap run."""


class SettingError(Error, ValueError):
    """A value a study cannot take: a bad axis, parameter, size or option."""


class BackendError(Error, RuntimeError):
    """The backend asked for cannot run (no GPU adapter, no f64), or failed."""


class IntegrationError(Error, RuntimeError):
    """The reference integrator gave up on a run."""


class DataError(Error, OSError):
    """A file or folder that cannot be read or written as it should be."""
