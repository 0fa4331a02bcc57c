"""Export the sampled controller step as embedded C and as standalone Python (docs/architecture.md).

What is exported is one CasADi SX Function with the signature of
:func:`usmc.synth.law.controller.step_function`::

    usmc_step(t, x[2n], qe[ne], z[nz], p[np]) -> (u[m], z_next[nz], status)

whatever is inside it (law, navigation, adaptation).  Exporters live in a registry,
:data:`EXPORTERS`, that models and synthesis know nothing about.  Each is
built from the Function and its metadata (:class:`ExportInfo`), renders its files as strings
with a pure :meth:`Exporter.render` and writes them with :meth:`Exporter.write`:

* ``"c"`` (:class:`CExporter`): CasADi's code generator for the Function, behind a documented
  C99 API with no heap allocation (``controller.h``, ``controller.c``) and a 100 Hz harness
  (``controller_main.c``);
* ``"python"`` (:class:`PythonExporter`): ``controller.py``, which runs the same expression
  graph instruction by instruction on Python floats with :mod:`math` (numpy only for the
  array interface, no CasADi), with C's IEEE 754 results where :mod:`math` would raise
  (division by zero, ``log(0)``, ``exp`` overflow, ``sin(inf)`` ...).

Both return the Function's status as an int (0 ok, 1 singular underactuation solve, 2 a
non-finite input or output) and its outputs unchanged.  :func:`render_all` renders every
file of ``usmc synthesize DESIGN --out DIR`` from a synthesis result.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Callable, Mapping, TypedDict

import casadi as ca

from usmc.errors import ExportError
from usmc.synth.law.controller import build_controller
from usmc.writing import write_folder

#: The CasADi version named in generated files (its stubs do not declare ``__version__``).
CASADI_VERSION = str(getattr(ca, "__version__", "?"))
#: Name of the Function as CasADi generates it; the public C API is ``usmc_step`` around it.
GENERATED_NAME = "usmc_cg_step"
#: Sizes of the step Function's inputs and outputs, in order, by :class:`ExportInfo` key.
_INPUTS = ("t", "x", "qe", "z", "p")
_OUTPUTS = ("u", "z_next", "status")
#: Status values 0 .. _STATUS_LIMIT - 1 pass through as ints; anything else (nan) becomes 2.
_STATUS_LIMIT = 128
_OP_NAMES = {getattr(ca, name): name for name in dir(ca) if name.startswith("OP_")}


class ExportInfo(TypedDict):
    """Metadata of an exported step Function: what the generated files document.

    Attributes
    ----------
    model, design : str
        Model and design names.
    dt : float
        Sample time in s (the controller state is advanced over it inside the Function).
    state : list of str
        Names of x = (q, q_dot), 2n entries.
    eliminated : list of str
        Names of qe, the eliminated (non-holonomic) coordinates; empty for holonomic models.
    controller_state : list of str
        Names of z.
    parameters : list of str
        Names of p, the controller's parameters.
    p_default : list of float
        Default p (what the controller believes), SI units.
    units : dict str -> str
        Units of the parameters (some may be missing).
    inputs : list of str
        Names of u.
    x0 : list of float
        The operating point (the state the C harness holds).
    z0 : list of float
        Controller state at x0 and t = 0.
    precision : str
        ``"double"`` or ``"single"``: the C type of the export.
    actuator : str
        What u drives: ``"torque"`` (no ``[actuator]`` or a torque one), ``"dc-motor"``, ``"pwm"``.
    command_unit : str
        Unit of u: ``"N m"``, ``"1"`` (a duty cycle in [-1, 1]) or ``"counts"``.
    """

    model: str
    design: str
    dt: float
    state: list[str]
    eliminated: list[str]
    controller_state: list[str]
    parameters: list[str]
    p_default: list[float]
    units: dict[str, str]
    inputs: list[str]
    x0: list[float]
    z0: list[float]
    precision: str
    actuator: str
    command_unit: str


#: Keys of :class:`ExportInfo` that metadata may leave out, and their defaults.
OPTIONAL_INFO = {"precision": "double", "actuator": "torque", "command_unit": "N m"}


def export_info(syn, dt: float = 0.01, controller=None, precision: str = "double") -> ExportInfo:
    """The metadata of a synthesis result's step Function (:func:`step_function` defaults).

    Parameters
    ----------
    syn : SynthesisResult
    dt : float
        Sample time in s.
    controller : Controller, optional
        ``build_controller(syn)`` when already built (the step Function's).
    precision : str
        ``"double"`` or ``"single"``.

    Returns
    -------
    ExportInfo
    """
    design = syn.design
    ctrl = controller if controller is not None else build_controller(syn)
    model = ctrl.law.model
    z0 = ctrl.initial_state(syn.x0, syn.p, design.free_value)
    act = getattr(design, "actuator", None)
    kind = str(act.type) if act is not None else "torque"
    unit = {"torque": "N m", "dc-motor": "1", "pwm": "counts"}[kind]
    return ExportInfo(
        model=model.name,
        design=design.name,
        dt=float(dt),
        state=list(model.state),
        eliminated=list(model.eliminated),
        controller_state=list(ctrl.z_names),
        parameters=list(model.parameters),
        p_default=[float(v) for v in syn.p],
        units={k: str(v) for k, v in model.units.items() if k in model.parameters},
        inputs=list(model.inputs),
        x0=[float(v) for v in syn.x0],
        z0=[float(v) for v in z0],
        precision=str(precision),
        actuator=kind,
        command_unit=unit,
    )


# --------------------------------------------------------------------------- registry


class Exporter(ABC):
    """A code generator for a step Function (see module docstring).

    Parameters
    ----------
    function : casadi.Function
        ``(t, x, qe, z, p) -> (u, z_next, status)``, sizes as in ``info``; an MX Function is
        expanded to SX.  Outputs with structural zeros are made dense.
    info : ExportInfo

    Raises
    ------
    ExportError
        When the signature or the sizes do not match ``info``, or the Function has free variables.
    """

    def __init__(self, function: ca.Function, info: ExportInfo):
        self.info = _checked_info(info)
        self.function = _canonical_once(function, self.info)

    @abstractmethod
    def render(self) -> dict[str, str]:
        """File name -> content; pure (writes nothing)."""

    def write(self, folder: str | Path) -> Path:
        """Write :meth:`render`'s files into ``folder`` atomically; returns the folder."""
        return write_folder(folder, self.render())


#: Exporters by target name.
EXPORTERS: dict[str, type[Exporter]] = {}


def register(name: str) -> Callable[[type[Exporter]], type[Exporter]]:
    """Class decorator: add an :class:`Exporter` to :data:`EXPORTERS` under ``name``."""

    def add(cls: type[Exporter]) -> type[Exporter]:
        EXPORTERS[name] = cls
        return cls

    return add


def _checked_info(info: Mapping) -> ExportInfo:
    info = {**OPTIONAL_INFO, **info}
    missing = sorted(set(ExportInfo.__annotations__) - set(info))
    if missing:
        raise ExportError(f"export metadata lacks {', '.join(missing)}")
    if len(info["p_default"]) != len(info["parameters"]):
        raise ExportError(
            f"export metadata: {len(info['parameters'])} parameters but {len(info['p_default'])} default values"
        )
    for key, names in (("x0", "state"), ("z0", "controller_state")):
        if len(info[key]) != len(info[names]):
            raise ExportError(f"export metadata: {key} has {len(info[key])} entries, {names} {len(info[names])}")
    for key in ("p_default", "x0", "z0"):
        if not all(math.isfinite(v) for v in info[key]):
            raise ExportError(f"export metadata: {key} must be finite")
    if info["precision"] not in ("double", "single"):
        raise ExportError(f"export metadata: precision is {info['precision']!r} (expected 'double' or 'single')")
    if not (math.isfinite(info["dt"]) and info["dt"] > 0):
        raise ExportError(f"export metadata: dt must be a positive number of seconds, got {info['dt']!r}")
    return ExportInfo(**{k: info[k] for k in ExportInfo.__annotations__})  # type: ignore[typeddict-item]


#: The last canonical forms: {id(function): (function, info, canonical)}; every exporter of one
#: :func:`usmc.synth.export.render_all` shares one (the merge of common subexpressions is the
#: costly part).  An entry holds its function, so the id is not reused while it lives.
_CANONICAL: dict[int, tuple[ca.Function, ExportInfo, ca.Function]] = {}


def _canonical_once(function: ca.Function, info: ExportInfo) -> ca.Function:
    """:func:`_canonical`, computed once for the same Function object and metadata."""
    hit = _CANONICAL.get(id(function))
    if hit is not None and hit[0] is function and hit[1] == info:
        return hit[2]
    canonical = _canonical(function, info)
    if len(_CANONICAL) >= 4:
        _CANONICAL.pop(next(iter(_CANONICAL)))
    _CANONICAL[id(function)] = (function, info, canonical)
    return canonical


def _canonical(function: ca.Function, info: ExportInfo) -> ca.Function:
    """The step Function as an SX Function named :data:`GENERATED_NAME`, outputs dense.

    Common subexpressions are merged (``casadi.cse``): the SX graph repeats identical
    nodes (segbot-hw: 67 sin/cos of 8 distinct arguments, 2604 instructions, 1515 after), and
    merging identical nodes changes no value.
    """
    if not function.is_a("SXFunction"):
        try:
            function = function.expand()
        except RuntimeError as err:
            reason = str(err).strip().splitlines()[-1]
            raise ExportError(f"{function.name()}: cannot be expanded to an SX Function ({reason})") from None
    if function.n_in() != len(_INPUTS) or function.n_out() != len(_OUTPUTS):
        raise ExportError(
            f"{function.name()}: needs inputs ({', '.join(_INPUTS)}) and outputs "
            f"({', '.join(_OUTPUTS)}), has {function.n_in()} inputs and {function.n_out()} outputs"
        )
    sizes_in = [1, len(info["state"]), len(info["eliminated"]), len(info["controller_state"]), len(info["parameters"])]
    sizes_out = [len(info["inputs"]), len(info["controller_state"]), 1]
    for kind, names, sizes, numel, nnz in (
        ("input", _INPUTS, sizes_in, function.numel_in, function.nnz_in),
        ("output", _OUTPUTS, sizes_out, function.numel_out, function.nnz_out),
    ):
        for i, (label, size) in enumerate(zip(names, sizes)):
            if numel(i) != size:
                raise ExportError(
                    f"{function.name()}: {kind} {i} ({label}) has {numel(i)} entries, the metadata names {size}"
                )
            if kind == "input" and nnz(i) != size:
                raise ExportError(f"{function.name()}: input {i} ({label}) is sparse; inputs must be dense")
    if function.has_free():
        raise ExportError(
            f"{function.name()}: has free variables {function.get_free()}; make them inputs or parameters"
        )
    args = function.sx_in()
    outs = ca.cse([ca.densify(o) for o in function.call(args)])
    return ca.Function(GENERATED_NAME, args, outs, function.name_in(), function.name_out())
