"""Error types. Each carries a one-line message meant for the user, naming the field,
line or value that is wrong; the CLI prints it and exits non-zero without a traceback."""


class AspringError(Exception):
    """Base class of every error the CLI reports as a one-line message."""


class ConfigError(AspringError):
    """A scenario or sweep config has an unknown key, a wrong type or a non-physical value."""


class UnreachableError(ConfigError):
    """A commanded base height lies outside what the leg can reach."""


class SimulationError(AspringError):
    """A simulation diverged (NaN state or a MuJoCo warning)."""


class LogError(AspringError):
    """A log file cannot be read or does not support a fit."""


class FitError(AspringError):
    """A spring fit is degenerate or infeasible."""
