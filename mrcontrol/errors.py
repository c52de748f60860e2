"""Exception types raised by mrcontrol.

Every error a user can cause by a bad value, a bad key or a bad file is one of these. They subclass
:class:`ValueError` (or :class:`TypeError`), so code that catches the standard exceptions keeps working,
and the command line turns them into one line on stderr.
"""

__all__ = ["MrcontrolError", "ParameterError", "UnknownKeyError", "ScenarioFileError", "AlgebraicLoopError"]


class MrcontrolError(Exception):
    """Base class of every error that mrcontrol raises on purpose."""


class ParameterError(MrcontrolError, ValueError):
    """A parameter value is out of its allowed range or of the wrong kind.

    The message names the field, the value and what is allowed.
    """


class UnknownKeyError(ParameterError):
    """A scenario section, key or keyword argument that mrcontrol does not know (a typo, usually)."""


class ScenarioFileError(MrcontrolError, ValueError):
    """A scenario file cannot be read or is not valid TOML."""


class AlgebraicLoopError(MrcontrolError, ValueError):
    """A diagram has a cycle of direct-feedthrough blocks, so its outputs cannot be computed in order."""
