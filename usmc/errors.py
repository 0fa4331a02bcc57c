"""Typed exceptions for user errors.

Every error a user can cause (a bad model file, an unknown name in ``--at``, a design that
names a coordinate the model lacks) is a subclass of :class:`UsmcError`, itself a
``ValueError``.  The CLI prints ``str(err)`` as one line and exits with code 2; library users
catch them like any ``ValueError``.
"""


class UsmcError(ValueError):
    """Base class of every user-facing error; the message is one line that says what and where."""


class ExpressionError(UsmcError):
    """An expression string cannot be parsed or names something undeclared.

    Attributes
    ----------
    position : int
        0-based character offset into the expression where the problem starts.
    """

    def __init__(self, message: str, position: int = 0):
        super().__init__(message)
        self.message = message
        self.position = position


class ModelError(UsmcError):
    """A model declaration (Python or TOML) is malformed or inconsistent."""


class InputError(UsmcError):
    """A command-line value (``--at``, ``--param``, a model name) is malformed or unknown."""


class DesignError(UsmcError):
    """A design file is malformed or inconsistent with its model."""


class ExportError(UsmcError):
    """A synthesis cannot be exported (a name that is not a C identifier, an unsupported operation)."""


class ConversionError(UsmcError):
    """A CasADi expression cannot be converted for display (an operation with no sympy counterpart)."""
