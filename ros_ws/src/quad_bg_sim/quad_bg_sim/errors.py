"""The simulator's own error, apart from the engine so that a command can name it cheaply."""


class SimulationError(RuntimeError):
    """The integration failed (a non-finite state): the message says when and with what step."""
