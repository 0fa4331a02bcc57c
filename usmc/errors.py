"""Typed exceptions for user errors.

Every error a user can cause (a bad model file, an unknown name in ``--at``, a design that
names a coordinate the model lacks) is a subclass of :class:`UsmcError`, itself a
``ValueError``.  The CLI prints ``str(err)`` as one line and exits with code 2; library users
catch them like any ``ValueError``.
"""


class UsmcError(ValueError):
    """Base class of every user-facing error; the message is one line that says what and where.

    ``exit_code`` is the CLI's exit code for the error (2: bad input).
    """

    exit_code = 2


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


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: the command stops, writes nothing and exits with 128 + signum.

    A ``BaseException`` (like ``KeyboardInterrupt``) so that no ``except Exception`` on the way
    mistakes it for a failure of the computation.

    Attributes
    ----------
    signum : int
        The signal number (2 for SIGINT, 15 for SIGTERM).
    """

    def __init__(self, signum: int):
        import signal

        self.signum = int(signum)
        try:
            name = signal.Signals(self.signum).name
        except ValueError:
            name = f"signal {self.signum}"
        super().__init__(f"interrupted ({name})")

    @property
    def exit_code(self) -> int:
        """128 + the signal number: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum


class DataError(UsmcError):
    """A logged data file (CSV for identification) is malformed or inconsistent with its model."""


class StabilityError(UsmcError):
    """A synthesised design is unstable or singular at its operating point (CLI exit code 4)."""

    exit_code = 4


class SingularLawError(StabilityError):
    """The control law is singular at the operating point: its linearisation is not finite."""
