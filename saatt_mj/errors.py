"""One exception hierarchy for the whole suite."""


class SaattError(Exception):
    """Base class of every error the suite raises on purpose."""


class ConfigError(SaattError):
    """A bad value in a scenario, suite, parameter file or command-line flag."""


class ScenarioError(ConfigError):
    """A malformed scenario spec (the message names the field)."""


class ModelError(SaattError):
    """A missing or unreadable model file (MJCF asset or LLM weights)."""


class SimulationError(SaattError):
    """A diverged or unstable simulation; ends one episode with a failure_reason."""


class RecordingError(SaattError):
    """A missing or corrupt rerun recording."""
