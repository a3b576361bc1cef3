"""User-facing error types (no heavy imports here, so the CLI can catch them cheaply)."""


class BipedbcError(Exception):
    """Base of the errors the command line prints as one line."""


class SimulationError(BipedbcError):
    """The physics produced a MuJoCo warning (non-finite or huge state): the episode is invalid."""


class RenderError(BipedbcError):
    """Rendering is not possible here (no GL backend, no display or no video encoder)."""


class CliError(BipedbcError):
    """A bad command-line request; ``code`` is the exit status."""

    def __init__(self, message: str, code: int = 1):
        super().__init__(message)
        self.code = code
