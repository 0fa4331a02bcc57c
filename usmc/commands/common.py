"""The typer app and what every command shares: option help, error handling, loading, output.

Every command runs inside :func:`_user_errors`, which

* installs the SIGINT/SIGTERM handlers of :mod:`usmc.interrupt` (exit 130 / 143, one line);
* keeps the numerical libraries quiet unless ``-v/--verbose``: Python warnings (numpy's
  ``RuntimeWarning``) are ignored and lines CasADi prints on stderr from C++ (``nlp_grad_f
  failed`` at IPOPT's first iterate, CVODES messages) are dropped, while usmc's own lines
  (``usmc: ...``) pass;
* turns a user error (:class:`~usmc.errors.UsmcError`) or an ``OSError`` into one line on
  stderr and exit code 2.

Usage errors of the parser (unknown option, missing argument, a value of the wrong type) are
one line and exit 2 as well (:class:`_Group`).
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import sys
import warnings
from typing import Iterator, Optional

import typer
from typer.core import TyperGroup

#: The base class of every usage error the parser raises (unknown option, missing argument, a
#: value of the wrong type): the click exception class that typer's public ``BadParameter``
#: derives from, found by name, since typer vendors its own copy of click.
_USAGE_ERROR = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")


def _flags_as_flags(command, ctx) -> None:
    """A boolean flag's help row shows no type column (``--json``, not ``--json <bool>``): its
    ``metavar`` is set to the empty text, which typer's help prints instead of the type."""
    for param in command.get_params(ctx):
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""


class _Group(TyperGroup):
    """The top-level group: usage errors as one line ``usmc: error: ...`` and exit 2; flags
    shown as flags in every command's help (:func:`_flags_as_flags`)."""

    def get_command(self, ctx, cmd_name):
        command = super().get_command(ctx, cmd_name)
        if command is not None:
            _flags_as_flags(command, ctx)
        return command

    def format_help(self, ctx, formatter):
        _flags_as_flags(self, ctx)
        return super().format_help(ctx, formatter)

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):  # type: ignore[override]
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except _USAGE_ERROR as err:
            if type(err).__name__ == "NoArgsIsHelpError":  # a group called without a command: its help
                ctx = getattr(err, "ctx", None)
                typer.echo(ctx.get_help() if ctx else "usmc --help", err=True)
                sys.exit(2)
            where = err.ctx.command_path if getattr(err, "ctx", None) else "usmc"  # type: ignore[attr-defined]
            message = " ".join(err.format_message().split())
            typer.echo(f"usmc: error: {where}: {message} (see {where} --help)", err=True)
            sys.exit(err.exit_code)
        except typer.Abort:
            typer.echo("usmc: aborted", err=True)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


# Markdown help: the lines of a docstring paragraph are joined and rewrapped, and [simulation]
# or [s] stay text (rich markup would take them for style tags and drop them).
app = typer.Typer(
    name="usmc",
    rich_markup_mode="markdown",
    help="Underactuated sliding-mode control: derive, verify, linearise, audit, synthesise, simulate, "
    "export and report.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=_Group,
)

_OPTIONS = {"verbose": False}


@app.callback()
def _main_options(
    verbose: bool = typer.Option(
        False, "-v", "--verbose", help="Show the warnings of the numerical libraries (numpy, CasADi, IPOPT)."
    ),
):
    """Underactuated sliding-mode control: derive, verify, linearise, audit, synthesise, simulate, export and report."""
    _OPTIONS["verbose"] = verbose


MODEL_HELP = "Built-in model name (see `usmc models`), or path to a model TOML file or a URDF file."
AT_HELP = "Operating point: name=value,... over states (theta, psi_dot) and inputs; others are 0."
PARAM_HELP = "Parameter overrides: name=value,..."
JSON_HELP = "Print machine-readable JSON on stdout."


class _OursOnly(io.TextIOBase):
    """A stderr that passes whole lines starting with ``usmc:`` and drops the rest.

    CasADi writes its C++ diagnostics through ``sys.stderr``; usmc's own messages all start
    with ``usmc:``.  Partial lines are buffered until their newline.
    """

    def __init__(self, real):
        self.real = real
        self.pending = ""

    def writable(self) -> bool:
        return True

    def write(self, text) -> int:
        self.pending += text
        *lines, self.pending = self.pending.split("\n")
        for line in lines:
            if line.startswith("usmc:"):
                self.real.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        self.real.flush()

    def isatty(self) -> bool:
        return self.real.isatty()


@contextlib.contextmanager
def _quiet_libraries() -> Iterator[None]:
    """Hide library warnings and foreign stderr lines unless ``-v`` (module docstring)."""
    if _OPTIONS["verbose"]:
        yield
        return
    real = sys.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sys.stderr = _OursOnly(real)  # type: ignore[assignment]
        try:
            yield
        finally:
            sys.stderr = real


def _fail(message: str, code: int) -> typer.Exit:
    message = " ".join(str(message).split()) or "error"
    typer.echo(f"usmc: {message}", err=True)
    return typer.Exit(code)


def _user_errors(fn):
    """Run a command: interrupts, quiet libraries, user errors as one line and exit 2 (module docstring)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from usmc import interrupt
        from usmc.errors import Interrupted, UsmcError

        try:
            with interrupt.handling(), _quiet_libraries():
                try:
                    return fn(*args, **kwargs)
                except Exception:
                    # A solver that swallowed the interrupt reports a failure; a CasADi call
                    # that dropped it returns None and the caller fails on it: the signal wins.
                    interrupt.check()
                    raise
        except Interrupted as err:
            raise _fail(str(err), err.exit_code) from None
        except UsmcError as err:
            raise _fail(f"error: {err}", getattr(err, "exit_code", 2)) from None
        except ValueError as err:
            linalg = getattr(sys.modules.get("numpy"), "linalg", None)
            if linalg is not None and isinstance(err, linalg.LinAlgError):
                raise _fail(f"error: a matrix at this point is not finite (the numbers overflow: {err})", 2) from None
            raise
        except ArithmeticError as err:  # OverflowError, FloatingPointError at a user's point
            raise _fail(f"error: the numbers overflow ({err})", 2) from None
        except BrokenPipeError:
            raise  # stdout closed early (usmc ... | head): typer exits quietly
        except OSError as err:
            where = f"{err.filename}: " if err.filename else ""
            raise _fail(f"error: {where}{err.strerror or err}", 2) from None

    return wrapper


def _number(
    value: float | None,
    flag: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
) -> float | None:
    """Check a number of the command line: finite and in [low, high] (``low_open``: > low).

    Raises
    ------
    InputError
        ``flag: value is ... (expected ...)``.
    """
    from usmc.errors import InputError

    if value is None:
        return None
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{flag}: {value} is not a finite number")
    if low is not None and (v <= low if low_open else v < low):
        raise InputError(f"{flag}: {v:g} is out of range (expected {'>' if low_open else '>='} {low:g})")
    if high is not None and v > high:
        raise InputError(f"{flag}: {v:g} is out of range (expected <= {high:g})")
    return v


def _assignments(text: Optional[str], flag: str) -> dict:
    """``name=value,...`` of the command line, each value finite (the flag names the error)."""
    from usmc.errors import InputError
    from usmc.models.expr import parse_assignments

    values = parse_assignments(text or "", flag)
    for name, v in values.items():
        if not math.isfinite(float(v)):
            raise InputError(f"{flag}: {name} = {v} is not a finite number")
    return values


#: Longest simulated time and most output steps of one run (a run beyond either is refused).
MAX_T_END = 1e5
MAX_STEPS = 1e7
#: Most integration substeps in one sample of a sampled run (of at most ``H_MAX`` s each, unrolled
#: in the compiled loop): a slower rate is refused, 1 / (MAX_SUBSTEPS H_MAX) = 4 Hz.
MAX_SUBSTEPS = 100


def _simulation_span(t_end: float, step: float, flag: str) -> None:
    """Refuse a run of more than :data:`MAX_STEPS` steps of ``step`` seconds over ``t_end``."""
    from usmc.errors import InputError

    steps = t_end / step
    if steps > MAX_STEPS:
        raise InputError(f"{flag}: {steps:.3g} steps of {step:g} s over {t_end:g} s (expected at most {MAX_STEPS:g})")


def _sample_substeps(rate: float, flag: str) -> None:
    """Refuse a sample rate whose one sample would take more than :data:`MAX_SUBSTEPS` substeps."""
    from usmc.errors import InputError
    from usmc.synth.sim.compiled import H_MAX

    substeps = 1.0 / (rate * H_MAX)
    if substeps > MAX_SUBSTEPS * (1 + 1e-9):
        raise InputError(
            f"{flag}: {rate:g} Hz holds each command {1.0 / rate:.3g} s, {substeps:.3g} integration substeps of "
            f"{H_MAX:g} s (expected at most {MAX_SUBSTEPS}: a rate >= {1.0 / (MAX_SUBSTEPS * H_MAX):g} Hz)"
        )


def _simulation_flags(design, t_end: float | None, rate: float | None, window: str | None):
    """Check ``--t-end``, ``--rate`` and ``--window`` of ``simulate`` against each other and the design.

    t_end in (0, :data:`MAX_T_END`], rate > 0 with at most :data:`MAX_SUBSTEPS` integration
    substeps per sample, at most :data:`MAX_STEPS` steps (of 1/rate when sampled, else of the
    0.01 s output step), window t0 <= t1 inside [0, t_end].

    Returns
    -------
    (t_end, rate, window) : float or None, float or None, (float, float) or None
    """
    from usmc.errors import InputError

    sim = design.simulation
    get = sim.get if isinstance(sim, dict) else (lambda key, default=None: getattr(sim, key, default))
    t_end = _number(t_end, "--t-end", low=0.0, low_open=True, high=MAX_T_END)
    rate = _number(rate, "--rate", low=0.0, low_open=True)
    span = t_end if t_end is not None else float(get("t_end", 10.0) or 10.0)
    hz = rate if rate is not None else design.rate
    if t_end is not None and t_end > float(get("t_end", 10.0) or 10.0):
        from usmc.synth.design.validate import reference_window_problem

        for key, text in (getattr(design, "reference", None) or {}).items():
            problem = reference_window_problem(text, t_end)
            if problem:
                raise InputError(f"--t-end: reference.{key}: {problem}")
    flag = "--rate" if rate is not None else "--t-end"
    if hz:
        _sample_substeps(float(hz), "--rate" if rate is not None else "[simulation] rate")
    _simulation_span(span, 1.0 / float(hz) if hz else 0.01, flag)
    win = None
    if window is not None:
        parts = window.split(",")
        try:
            win = tuple(float(v) for v in parts)
        except ValueError:
            raise InputError(f"--window: {window!r} is not t0,t1 (expected two numbers in s)") from None
        if len(win) != 2:
            raise InputError(f"--window: {window!r} is not t0,t1 (expected two numbers in s)")
        for v in win:
            _number(v, "--window", low=0.0, high=span)
        if win[1] < win[0]:
            raise InputError(f"--window: {window!r} has t1 < t0 (expected 0 <= t0 <= t1 <= {span:g})")
    return t_end, rate, win


def _load(model: str, param: Optional[str], regular: bool = True):
    """The model by name or file, with ``--param`` overrides.

    With ``regular`` (every command but ``verify``, which reports it as a failed check) a mass
    matrix that is singular or indefinite at q = 0 or at seeded states is exit 2
    (:meth:`usmc.models.model.Model.mass_matrix_problem`).
    """
    from usmc.models import get_model

    overrides = _assignments(param, "--param")
    m = get_model(model)
    m = m.with_parameters(overrides) if overrides else m
    if regular:
        m.require_regular_mass_matrix()
    return m


def _finite_or_fail(data, where: str, what: str = "the result") -> None:
    """Exit 2 when numbers computed at a user's point overflowed (inf or nan anywhere in ``data``)."""
    from usmc.errors import InputError

    def bad(v) -> bool:
        if isinstance(v, dict):
            return any(bad(x) for x in v.values())
        if isinstance(v, (list, tuple)):
            return any(bad(x) for x in v)
        try:
            return not math.isfinite(float(v))
        except (TypeError, ValueError):
            return False

    for key, value in data.items() if isinstance(data, dict) else [(what, data)]:
        if bad(value):
            raise InputError(f"{where}: {key} is not finite at this point (the numbers overflow)")


def _at(text: Optional[str]) -> dict:
    return _assignments(text, "--at")


@contextlib.contextmanager
def _progress(description: str):
    """Show the stages of the work inside the block on stderr (see :mod:`usmc.progress`).

    On a terminal: a transient spinner whose text follows the library's stages and counts. When
    stderr is not a terminal (CI, pipes, ``make demo`` into a log): one line per stage,
    ``usmc: <stage>``, so that long work is never silent; ``USMC_PROGRESS=0`` turns those
    lines off (the test suite does, so that its error-output checks see only errors).
    """
    import os

    from usmc import progress

    if not sys.stderr.isatty():
        if os.environ.get("USMC_PROGRESS", "1") == "0":
            yield
            return
        seen: list[str] = []

        def log(text: str, done: float | None = None, total: float | None = None, unit: str = "") -> None:
            if done is None and (not seen or seen[-1] != text):
                seen.append(text)
                print(f"usmc: {text}", file=sys.__stderr__ or sys.stderr, flush=True)

        log(description)
        with progress.reporting(log):
            yield
        return
    from rich.console import Console
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    with Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=Console(file=sys.__stderr__ or sys.stderr),
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=None)

        def show(text: str, done: float | None = None, total: float | None = None, unit: str = "") -> None:
            label = text if done is None else f"{text} {done:.4g} / {total:.4g} {unit}".rstrip()
            bar.update(task, description=label)

        with progress.reporting(show):
            yield


def _emit_json(data) -> None:
    from usmc.jsonio import dumps  # strict: non-finite numbers as null with a reason

    typer.echo(dumps(data))


def _is_coordinate_like(model, expr) -> bool:
    """A definition linear in the coordinates (phi = R (psi_r - psi_l) / W) is an eliminated angle."""
    import casadi as ca

    q = model.symbols.q
    return (
        not ca.depends_on(expr, model.symbols.q_dot)
        and not ca.depends_on(ca.jacobian(expr, q), q)
        and ca.depends_on(expr, q)
    )


DESIGN_HELP = "Built-in design name (see `usmc designs`) or path to a design TOML file."
