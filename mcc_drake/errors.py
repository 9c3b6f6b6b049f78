"""The project's exception hierarchy: every error a user can cause derives from MccError."""


class MccError(Exception):
    """Root of every error raised by mcc_drake on purpose."""


class ConfigError(MccError, ValueError):
    """A configuration value (scenario, stage config, motion file) is missing or out of range."""


class ModelError(MccError):
    """The robot or scene model cannot be built or the engines disagree."""


class SensorError(MccError):
    """Sensor data is malformed (wrong size, non-finite where not allowed)."""


class SolverError(MccError):
    """A numerical solver failed in a way the caller must handle."""


class ProtocolError(MccError):
    """A packet of the hardware wire protocol is malformed."""
