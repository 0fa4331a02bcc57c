"""Export the sampled controller step as embedded C and as standalone Python (SPEC section 2).

What is exported is one CasADi SX Function with the signature of
:func:`usmc.synth.controller.step_function`::

    usmc_step(t, x[2n], qe[ne], z[nz], p[np]) -> (u[m], z_next[nz], status)

whatever is inside it (law, navigation, adaptation).  Exporters live in a registry,
:data:`EXPORTERS`, that models and synthesis know nothing about (STYLE practice 5).  Each is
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

import inspect
import math
import re
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Callable, Mapping, TypedDict

import casadi as ca

from usmc.errors import UsmcError
from usmc.synth.controller import build_controller, step_function
from usmc.writing import write_folder

#: Name of the Function as CasADi generates it; the public C API is ``usmc_step`` around it.
GENERATED_NAME = "usmc_cg_step"
#: Sizes of the step Function's inputs and outputs, in order, by :class:`ExportInfo` key.
_INPUTS = ("t", "x", "qe", "z", "p")
_OUTPUTS = ("u", "z_next", "status")
#: Status values 0 .. _STATUS_LIMIT - 1 pass through as ints; anything else (nan) becomes 2.
_STATUS_LIMIT = 128
_OP_NAMES = {getattr(ca, name): name for name in dir(ca) if name.startswith("OP_")}


class ExportError(UsmcError):
    """A Function or its metadata cannot be exported (wrong signature, unsupported operation)."""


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


def export_info(syn, dt: float = 0.01) -> ExportInfo:
    """The metadata of a synthesis result's step Function (:func:`step_function` defaults).

    Parameters
    ----------
    syn : SynthesisResult
    dt : float
        Sample time in s.

    Returns
    -------
    ExportInfo
    """
    design = syn.design
    ctrl = build_controller(syn)
    model = ctrl.law.model
    z0 = ctrl.initial_state(syn.x0, syn.p, design.free_value)
    return ExportInfo(
        model=model.name, design=design.name, dt=float(dt), state=list(model.state),
        eliminated=list(model.eliminated), controller_state=list(ctrl.z_names),
        parameters=list(model.parameters), p_default=[float(v) for v in syn.p],
        units={k: str(v) for k, v in model.units.items() if k in model.parameters},
        inputs=list(model.inputs), x0=[float(v) for v in syn.x0], z0=[float(v) for v in z0],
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
        self.function = _canonical(function, self.info)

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


def render_all(syn, dt: float = 0.01) -> dict[str, str]:
    """Every registered exporter's files for a synthesis result's step Function.

    Parameters
    ----------
    syn : SynthesisResult
    dt : float
        Sample time in s.

    Returns
    -------
    dict
        ``controller.c``, ``controller.h``, ``controller_main.c``, ``controller.py`` -> content.
    """
    function = step_function(syn, dt)
    info = export_info(syn, dt)
    files: dict[str, str] = {}
    for name, cls in EXPORTERS.items():
        rendered = cls(function, info).render()
        clash = sorted(set(files) & set(rendered))
        if clash:
            raise ExportError(f"exporter {name!r} renders {', '.join(clash)}, already rendered by another exporter")
        files.update(rendered)
    return files


def _checked_info(info: Mapping) -> ExportInfo:
    missing = sorted(set(ExportInfo.__annotations__) - set(info))
    if missing:
        raise ExportError(f"export metadata lacks {', '.join(missing)}")
    if len(info["p_default"]) != len(info["parameters"]):
        raise ExportError(f"export metadata: {len(info['parameters'])} parameters but "
                          f"{len(info['p_default'])} default values")
    for key, names in (("x0", "state"), ("z0", "controller_state")):
        if len(info[key]) != len(info[names]):
            raise ExportError(f"export metadata: {key} has {len(info[key])} entries, {names} {len(info[names])}")
    for key in ("p_default", "x0", "z0"):
        if not all(math.isfinite(v) for v in info[key]):
            raise ExportError(f"export metadata: {key} must be finite")
    if not (math.isfinite(info["dt"]) and info["dt"] > 0):
        raise ExportError(f"export metadata: dt must be a positive number of seconds, got {info['dt']!r}")
    return ExportInfo(**{k: info[k] for k in ExportInfo.__annotations__})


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
        raise ExportError(f"{function.name()}: needs inputs ({', '.join(_INPUTS)}) and outputs "
                          f"({', '.join(_OUTPUTS)}), has {function.n_in()} inputs and {function.n_out()} outputs")
    sizes_in = [1, len(info["state"]), len(info["eliminated"]), len(info["controller_state"]),
                len(info["parameters"])]
    sizes_out = [len(info["inputs"]), len(info["controller_state"]), 1]
    for kind, names, sizes, numel, nnz in (
        ("input", _INPUTS, sizes_in, function.numel_in, function.nnz_in),
        ("output", _OUTPUTS, sizes_out, function.numel_out, function.nnz_out),
    ):
        for i, (label, size) in enumerate(zip(names, sizes)):
            if numel(i) != size:
                raise ExportError(f"{function.name()}: {kind} {i} ({label}) has {numel(i)} entries, "
                                  f"the metadata names {size}")
            if kind == "input" and nnz(i) != size:
                raise ExportError(f"{function.name()}: input {i} ({label}) is sparse; inputs must be dense")
    if function.has_free():
        raise ExportError(f"{function.name()}: has free variables {function.get_free()}; "
                          "make them inputs or parameters")
    args = function.sx_in()
    outs = ca.cse([ca.densify(o) for o in function.call(args)])
    return ca.Function(GENERATED_NAME, args, outs, function.name_in(), function.name_out())


# --------------------------------------------------------------------------- C

@register("c")
class CExporter(Exporter):
    """C99 export: ``controller.h`` (the API), ``controller.c``, ``controller_main.c``.

    ``controller.c`` holds CasADi's generated code for the Function (internal symbols
    prefixed ``usmc_cg_``) and, after it, the stable API declared in ``controller.h``::

        int usmc_step(double t, const double x[USMC_NX], const double qe[USMC_NQE],
                      const double z_in[USMC_NZ], const double p[USMC_NP],
                      double u[USMC_NU], double z_out[USMC_NZ]);

    (an empty argument is declared as a pointer and may be NULL: C99 has no zero-length
    arrays).  Work arrays are automatic, sized by the ``USMC_SZ_*`` macros read from the
    generated ``usmc_cg_step_work``; nothing is allocated on the heap.
    """

    def render(self) -> dict[str, str]:
        """``controller.h``, ``controller.c``, ``controller_main.c`` -> content."""
        options = {"casadi_real": "double", "casadi_int": "int", "with_header": False, "with_export": False,
                   "prefix": "usmc_cg", "static_aux": True}
        generator = ca.CodeGenerator("controller", options)
        generator.add(self.function)
        code = generator.dump()
        return {
            "controller.h": _c_header(self.info, self.function),
            "controller.c": _c_source(self.info, self.function, code, _work_sizes(code, GENERATED_NAME)),
            "controller_main.c": _c_main(self.info),
        }


def _work_sizes(code: str, name: str) -> dict[str, int]:
    """Sizes of arg, res, iw and w that the generated ``<name>_work`` reports."""
    start = code.find(f"int {name}_work(")
    found = dict(re.findall(r"\*sz_(arg|res|iw|w) = (\d+);", code[start:code.find("}", start)])) if start >= 0 else {}
    if set(found) != {"arg", "res", "iw", "w"}:
        raise ExportError(f"cannot read the work sizes from CasADi {ca.__version__}'s generated {name}_work")
    return {key: int(value) for key, value in found.items()}


def _c_comment(text: str) -> str:
    """Text that is safe inside a C block comment."""
    return " ".join(str(text).split()).replace("/*", "/ *").replace("*/", "* /")


def _c_string(text: str) -> str:
    """A C string literal (quotes, backslashes, trigraph '?' and control characters escaped)."""
    out = []
    for ch in str(text):
        if ch in '"\\?':
            out.append("\\" + ch)
        elif " " <= ch <= "~":
            out.append(ch)
        else:
            out.extend(f"\\{b:03o}" for b in ch.encode())
    return '"' + "".join(out) + '"'


def _c_double(value: float) -> str:
    """A finite double as a C literal that reads back exactly."""
    return repr(float(value))


def _c_idents(names: list[str], what: str) -> list[str]:
    """Macro suffixes for names (non-identifier characters become '_'), unique or an error."""
    idents = [re.sub(r"\W", "_", name, flags=re.ASCII) for name in names]
    for i, ident in enumerate(idents):
        if idents.index(ident) != i:
            raise ExportError(f"{what} names {names[idents.index(ident)]!r} and {names[i]!r} both become C macro "
                              f"suffix {ident!r}; rename one")
    return idents


def _c_array_param(const: bool, name: str, size_macro: str, size: int) -> str:
    """``const double x[USMC_NX]``, or a pointer when the size is 0."""
    qualifier = "const " if const else ""
    return f"{qualifier}double {name}[{size_macro}]" if size else f"{qualifier}double *{name}"


def _c_prototype(info: ExportInfo) -> str:
    nx, nqe, nz = len(info["state"]), len(info["eliminated"]), len(info["controller_state"])
    nparam, nu = len(info["parameters"]), len(info["inputs"])
    params = ["double t", _c_array_param(True, "x", "USMC_NX", nx), _c_array_param(True, "qe", "USMC_NQE", nqe),
              _c_array_param(True, "z_in", "USMC_NZ", nz), _c_array_param(True, "p", "USMC_NP", nparam),
              _c_array_param(False, "u", "USMC_NU", nu), _c_array_param(False, "z_out", "USMC_NZ", nz)]
    return "int usmc_step(" + ", ".join(params[:4]) + ",\n              " + ", ".join(params[4:]) + ")"


def _c_index_block(prefix: str, title: str, names: list[str], notes: list[str]) -> str:
    lines = [f"/* {_c_comment(title)} */"]
    if not names:
        lines.append("/*   (none) */")
    for i, (ident, note) in enumerate(zip(_c_idents(names, title), notes)):
        lines.append(f"#define {prefix}{ident} {i}  /* {_c_comment(note)} */")
    return "\n".join(lines)


def _c_initialiser(values: list[float]) -> str:
    """``{ v0, v1, ... }``; ``{ 0.0 }`` for none (arrays are declared USMC_DIM(n) >= 1 long)."""
    return "{ " + (", ".join(_c_double(v) for v in values) or "0.0") + " }"


def _c_header(info: ExportInfo, fn: ca.Function) -> str:
    units = info["units"]
    nx, nqe, nz = len(info["state"]), len(info["eliminated"]), len(info["controller_state"])
    nparam, nu = len(info["parameters"]), len(info["inputs"])
    p_notes = [f"{name} = {_c_double(v)} {units.get(name, '')}".rstrip()
               for name, v in zip(info["parameters"], info["p_default"])]
    z_notes = [f"{name}, {_c_double(v)} at the operating point" for name, v in zip(info["controller_state"], info["z0"])]
    return f"""\
/*
 * controller.h - USMC tracking controller, design {_c_comment(info['design'])} (model {_c_comment(info['model'])}).
 *
 * Generated by usmc from its CasADi step Function ({fn.n_instructions()} instructions after common-
 * subexpression elimination) with the CasADi {ca.__version__} code generator.  Do not edit;
 * regenerate with usmc synthesize.
 *
 * Call usmc_step() once per sample period USMC_DT (s).  C99, no heap allocation, reentrant
 * (work arrays live on the caller's stack).  Compile controller.c with this header; link -lm.
 *
 *     const double p[USMC_DIM(USMC_NP)] = USMC_P_DEFAULT;
 *     double z[USMC_DIM(USMC_NZ)] = ...;          (the controller state, see USMC_Z_*)
 *     double u[USMC_NU];
 *     every USMC_DT seconds:
 *         read x (USMC_X_*) and qe (USMC_QE_*), then
 *         status = usmc_step(t, x, qe, z, p, u, z);    (z_out may alias z_in)
 *         apply u if status == USMC_STATUS_OK (u is 0 otherwise)
 *
 * All quantities are in SI units (m, rad, s, kg, N, N m) unless a parameter says otherwise.
 */
#ifndef USMC_CONTROLLER_H
#define USMC_CONTROLLER_H

#ifdef __cplusplus
extern "C" {{
#endif

#define USMC_MODEL {_c_string(info['model'])}
#define USMC_DESIGN {_c_string(info['design'])}
#define USMC_DT {_c_double(info['dt'])}  /* sample time in s */

#define USMC_NX {nx}   /* x = (q, q_dot): measured coordinates and rates */
#define USMC_NQE {nqe}  /* qe: eliminated coordinates, reconstructed from the rolling constraints */
#define USMC_NZ {nz}   /* z: controller state, advanced by usmc_step */
#define USMC_NP {nparam}  /* p: the controller's model parameters */
#define USMC_NU {nu}   /* u: inputs */

/* Length to declare an array of n entries with: C99 has no zero-length arrays. */
#define USMC_DIM(n) ((n) > 0 ? (n) : 1)

/* Return values of usmc_step. */
#define USMC_STATUS_OK 0          /* u and z_out computed */
#define USMC_STATUS_SINGULAR 1    /* the underactuation solve is singular here: u = 0, z_out = z_in */
#define USMC_STATUS_NOT_FINITE 2  /* an input or output is not finite: u = 0, z_out = z_in (0 if not finite) */

{_c_index_block("USMC_X_", "State x: index, name", info["state"], info["state"])}

{_c_index_block("USMC_QE_", "Eliminated coordinates qe: index, name", info["eliminated"], info["eliminated"])}

{_c_index_block("USMC_Z_", "Controller state z: index, name, value at the operating point",
                info["controller_state"], z_notes)}

{_c_index_block("USMC_P_", "Parameters p: index, name = default value and unit", info["parameters"], p_notes)}
/* Initialiser of p with the defaults above: const double p[USMC_DIM(USMC_NP)] = USMC_P_DEFAULT; */
#define USMC_P_DEFAULT {_c_initialiser(info["p_default"])}

{_c_index_block("USMC_U_", "Inputs u: index, name", info["inputs"], info["inputs"])}

/*
 * One controller sample at time t (s).
 *
 *   x      measured state, USMC_NX entries (USMC_X_*)
 *   qe     eliminated coordinates, USMC_NQE entries (USMC_QE_*); may be NULL if USMC_NQE == 0
 *   z_in   controller state, USMC_NZ entries (USMC_Z_*); may be NULL if USMC_NZ == 0
 *   p      controller parameters, USMC_NP entries (USMC_P_*; defaults USMC_P_DEFAULT)
 *   u      out: inputs, USMC_NU entries (USMC_U_*)
 *   z_out  out: controller state for the next sample; may be z_in itself (updated in place)
 *
 * Returns USMC_STATUS_OK, USMC_STATUS_SINGULAR or USMC_STATUS_NOT_FINITE; u and z_out are
 * finite in every case.  u and z_out must not overlap x, qe or p.
 */
{_c_prototype(info)};

#ifdef __cplusplus
}}
#endif

#endif /* USMC_CONTROLLER_H */
"""


def _c_source(info: ExportInfo, fn: ca.Function, code: str, work: dict[str, int]) -> str:
    nz = len(info["controller_state"])
    if nz:
        copy = ("    double z_copy[USMC_NZ];  /* z_out may alias z_in: the generated code may write\n"
                "                                z_next before it has read all of z */\n"
                "    int i;\n")
        fill = "    for (i = 0; i < USMC_NZ; ++i) z_copy[i] = z_in[i];\n"
        z_arg = "z_copy"
    else:
        copy = fill = ""
        z_arg = "z_in"
    return f"""\
/*
 * controller.c - USMC tracking controller, design {_c_comment(info['design'])} (model {_c_comment(info['model'])}):
 * the API of controller.h around CasADi's generated code for the step Function
 * ({fn.n_instructions()} instructions after common-subexpression elimination).  Generated by usmc
 * with CasADi {ca.__version__}; do not edit.
 */
#include "controller.h"

/* ------------------------------------------------------------ CasADi-generated code
 * Internal: symbols are prefixed usmc_cg_ and may change between versions; use usmc_step.
 * The generated entry points take work arguments (iw, w, mem) that an SX Function need
 * not read, so -Wunused-parameter is silenced for this block only. */
#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif

{code.strip()}

#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

/* ------------------------------------------------------------ the API of controller.h */

/* Work sizes, as {GENERATED_NAME}_work() reports them: arguments, results, integer and real work. */
#define USMC_SZ_ARG {work['arg']}
#define USMC_SZ_RES {work['res']}
#define USMC_SZ_IW {work['iw']}
#define USMC_SZ_W {work['w']}

{_c_prototype(info)}
{{
    const casadi_real *arg[USMC_SZ_ARG];
    casadi_real *res[USMC_SZ_RES];
    casadi_int iw[USMC_DIM(USMC_SZ_IW)];
    casadi_real w[USMC_DIM(USMC_SZ_W)];
{copy}    double status = USMC_STATUS_NOT_FINITE;

{fill}    arg[0] = &t;
    arg[1] = x;
    arg[2] = qe;
    arg[3] = {z_arg};
    arg[4] = p;
    res[0] = u;
    res[1] = z_out;
    res[2] = &status;
    /* An SX Function's generated code always returns 0. */
    (void) {GENERATED_NAME}(arg, res, iw, w, 0);
    /* status is a small non-negative integer; the range check keeps the conversion defined for nan. */
    return (status >= 0.0 && status < {_STATUS_LIMIT}.0) ? (int) status : USMC_STATUS_NOT_FINITE;
}}
"""


def _c_main(info: ExportInfo) -> str:
    nqe = len(info["eliminated"])
    return f"""\
/*
 * controller_main.c - a fixed-step loop at 1/USMC_DT Hz around usmc_step(): an example and a smoke test.
 *
 * The plant is not simulated: x is held at the operating point and qe at 0 while t advances by
 * USMC_DT and the controller state is fed back (z_out -> z_in, in place).  Prints the status and
 * u every PRINT_EVERY steps and a summary.  Generated by usmc; do not edit.
 *
 *     cc -std=c99 -O2 controller.c controller_main.c -lm -o controller_main
 */
#include <stdio.h>

#include "controller.h"

#define STEPS 1000
#define PRINT_EVERY 100

int main(void)
{{
    static const double x[USMC_NX] = {_c_initialiser(info["x0"])};
    const double qe[USMC_DIM(USMC_NQE)] = {_c_initialiser([0.0] * nqe)};
    double z[USMC_DIM(USMC_NZ)] = {_c_initialiser(info["z0"])};
    const double p[USMC_DIM(USMC_NP)] = USMC_P_DEFAULT;
    double u[USMC_NU];
    long count[3] = {{0, 0, 0}};
    int k, i;

    printf("usmc controller %s (model %s): %d steps of %g s\\n", USMC_DESIGN, USMC_MODEL, STEPS, USMC_DT);
    for (k = 0; k < STEPS; ++k) {{
        double t = k * USMC_DT;
        int status = usmc_step(t, x, qe, z, p, u, z);
        count[status >= 0 && status <= 2 ? status : USMC_STATUS_NOT_FINITE] += 1;
        if (k % PRINT_EVERY == 0 || k == STEPS - 1) {{
            printf("step %d t %.17g status %d u", k, t, status);
            for (i = 0; i < USMC_NU; ++i) {{
                printf(" %.17g", u[i]);
            }}
            printf("\\n");
        }}
    }}
    printf("done: %d steps, ok %ld, singular %ld, not finite %ld\\n", STEPS, count[0], count[1], count[2]);
    return 0;
}}
"""


# --------------------------------------------------------------------------- Python
# C semantics on Python floats.  These functions are copied verbatim into controller.py
# (inspect.getsource), each only where an instruction needs it: IEEE 754 / C99 results where
# math raises (ValueError for a domain or pole error, OverflowError) or Python raises
# ZeroDivisionError.


def _c_call(f, x, fallback):
    """f(x) as C's libm gives it: ``fallback`` (inf on overflow, nan off the domain) where math raises."""
    try:
        return f(x)
    except (ValueError, OverflowError):
        return fallback


def _div0(a, b):
    """a / b for b == +-0 as in C: nan for 0/0 and nan/0, else an infinity signed by a and b."""
    if a != a or a == 0.0:
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


def _sqrt(x):
    """C sqrt: nan below 0 (and -0.0 for -0.0)."""
    return math.sqrt(x) if x >= 0.0 else math.nan


def _log(x):
    """C log: -inf at 0, nan below."""
    if x > 0.0:
        return math.log(x)
    return -math.inf if x == 0.0 else math.nan


def _log1p(x):
    """C log1p: -inf at -1, nan below."""
    if x > -1.0:
        return math.log1p(x)
    return -math.inf if x == -1.0 else math.nan


















def _atanh(x):
    """C atanh: +-inf at +-1, nan outside [-1, 1]."""
    if x == 1.0 or x == -1.0:
        return math.copysign(math.inf, x)
    try:
        return math.atanh(x)
    except ValueError:
        return math.nan


def _sinh(x):
    """C sinh: +-inf on overflow."""
    try:
        return math.sinh(x)
    except OverflowError:
        return math.copysign(math.inf, x)


def _cosh(x):
    """C cosh: inf on overflow."""
    try:
        return math.cosh(x)
    except OverflowError:
        return math.inf


def _pow(x, y):
    """C pow: +-inf on overflow and at 0 to a negative power, nan for a negative base to a fraction."""
    try:
        return math.pow(x, y)
    except OverflowError:
        return -math.inf if x < 0.0 and y % 2.0 == 1.0 else math.inf
    except ValueError:
        if x == 0.0:
            return math.copysign(math.inf, x) if y % 2.0 == 1.0 else math.inf
        return math.nan


def _floor(x):
    """C floor: a float, +-inf and nan unchanged, the sign of zero kept."""
    return math.copysign(float(math.floor(x)), x) if math.isfinite(x) else x


def _ceil(x):
    """C ceil: a float, +-inf and nan unchanged, the sign of zero kept."""
    return math.copysign(float(math.ceil(x)), x) if math.isfinite(x) else x


def _fmod(x, y):
    """C fmod: nan for y == 0 or infinite x."""
    try:
        return math.fmod(x, y)
    except ValueError:
        return math.nan


def _remainder(x, y):
    """C remainder: nan for y == 0 or infinite x."""
    try:
        return math.remainder(x, y)
    except ValueError:
        return math.nan


def _fmin(x, y):
    """C fmin: a nan argument is ignored."""
    if x != x:
        return y
    if y != y:
        return x
    return x if x < y else y


def _fmax(x, y):
    """C fmax: a nan argument is ignored."""
    if x != x:
        return y
    if y != y:
        return x
    return x if x > y else y


#: CasADi operation -> (Python expression of its work variables {0}, {1}; helpers it needs).
_PY_OPS: dict[int, tuple[str, tuple[Callable, ...]]] = {
    ca.OP_ADD: ("{0} + {1}", ()),
    ca.OP_SUB: ("{0} - {1}", ()),
    ca.OP_MUL: ("{0} * {1}", ()),
    ca.OP_DIV: ("{0} / {1} if {1} else _div0({0}, {1})", (_div0,)),
    ca.OP_NEG: ("-{0}", ()),
    ca.OP_TWICE: ("2.0 * {0}", ()),
    ca.OP_SQ: ("{0} * {0}", ()),
    ca.OP_INV: ("1.0 / {0} if {0} else _div0(1.0, {0})", (_div0,)),
    ca.OP_FABS: ("abs({0})", ()),
    ca.OP_SIGN: ("-1.0 if {0} < 0.0 else (1.0 if {0} > 0.0 else {0})", ()),
    ca.OP_SQRT: ("_sqrt({0})", (_sqrt,)),
    ca.OP_EXP: ("_c_call(math.exp, {0}, math.inf)", (_c_call,)),
    ca.OP_EXPM1: ("_c_call(math.expm1, {0}, math.inf)", (_c_call,)),
    ca.OP_LOG: ("_log({0})", (_log,)),
    ca.OP_LOG1P: ("_log1p({0})", (_log1p,)),
    ca.OP_POW: ("_pow({0}, {1})", (_pow,)),
    ca.OP_CONSTPOW: ("_pow({0}, {1})", (_pow,)),
    ca.OP_SIN: ("_c_call(math.sin, {0}, math.nan)", (_c_call,)),
    ca.OP_COS: ("_c_call(math.cos, {0}, math.nan)", (_c_call,)),
    ca.OP_TAN: ("_c_call(math.tan, {0}, math.nan)", (_c_call,)),
    ca.OP_ASIN: ("_c_call(math.asin, {0}, math.nan)", (_c_call,)),
    ca.OP_ACOS: ("_c_call(math.acos, {0}, math.nan)", (_c_call,)),
    ca.OP_ATAN: ("math.atan({0})", ()),
    ca.OP_ATAN2: ("math.atan2({0}, {1})", ()),
    ca.OP_SINH: ("_sinh({0})", (_sinh,)),
    ca.OP_COSH: ("_cosh({0})", (_cosh,)),
    ca.OP_TANH: ("math.tanh({0})", ()),
    ca.OP_ASINH: ("math.asinh({0})", ()),
    ca.OP_ACOSH: ("_c_call(math.acosh, {0}, math.nan)", (_c_call,)),
    ca.OP_ATANH: ("_atanh({0})", (_atanh,)),
    ca.OP_ERF: ("math.erf({0})", ()),
    ca.OP_HYPOT: ("math.hypot({0}, {1})", ()),
    ca.OP_FLOOR: ("_floor({0})", (_floor,)),
    ca.OP_CEIL: ("_ceil({0})", (_ceil,)),
    ca.OP_FMOD: ("_fmod({0}, {1})", (_fmod,)),
    ca.OP_REMAINDER: ("_remainder({0}, {1})", (_remainder,)),
    ca.OP_COPYSIGN: ("math.copysign({0}, {1})", ()),
    ca.OP_FMIN: ("_fmin({0}, {1})", (_fmin,)),
    ca.OP_FMAX: ("_fmax({0}, {1})", (_fmax,)),
    ca.OP_LT: ("1.0 if {0} < {1} else 0.0", ()),
    ca.OP_LE: ("1.0 if {0} <= {1} else 0.0", ()),
    ca.OP_EQ: ("1.0 if {0} == {1} else 0.0", ()),
    ca.OP_NE: ("1.0 if {0} != {1} else 0.0", ()),
    ca.OP_NOT: ("0.0 if {0} else 1.0", ()),
    ca.OP_AND: ("1.0 if {0} and {1} else 0.0", ()),
    ca.OP_OR: ("1.0 if {0} or {1} else 0.0", ()),
    ca.OP_IF_ELSE_ZERO: ("{1} if {0} else 0.0", ()),
}

#: Operations the Python exporter translates (the rest raise :class:`ExportError`).
PYTHON_OPERATIONS = frozenset(_PY_OPS) | {ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT}


@register("python")
class PythonExporter(Exporter):
    """Standalone Python export: ``controller.py`` (numpy and math only, no CasADi).

    The module evaluates the Function's instructions in order, one statement each, on
    Python floats, and offers::

        usmc_step(t, x, qe, z, p) -> (u, z_next, status)

    with numpy arrays in and out and an int status, plus the sizes (``NX`` ...), names
    (``STATE_NAMES`` ...), ``P_DEFAULT``, ``X0``, ``Z0`` and ``DT`` as module constants.

    Raises
    ------
    ExportError
        From :meth:`render`, naming the operation, when the Function uses one outside
        :data:`PYTHON_OPERATIONS` (e.g. calls to other Functions, ``erfinv``).
    """

    def render(self) -> dict[str, str]:
        """``controller.py`` -> content."""
        body, helpers = _python_body(self.function)
        return {"controller.py": _python_module(self.info, self.function, body, helpers)}


def _py_float(value: float) -> str:
    if math.isnan(value):
        return "math.nan"
    if math.isinf(value):
        return "math.inf" if value > 0 else "-math.inf"
    return repr(float(value))


def _python_body(fn: ca.Function) -> tuple[list[str], list[Callable]]:
    """One statement per instruction, and the helpers they call (in first-use order)."""
    lines: list[str] = []
    helpers: list[Callable] = []
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_CONST:
            lines.append(f"w{outs[0]} = {_py_float(fn.instruction_constant(k))}")
        elif op == ca.OP_INPUT:
            lines.append(f"w{outs[0]} = arg{ins[0]}[{ins[1]}]")
        elif op == ca.OP_OUTPUT:
            lines.append(f"res{outs[0]}[{outs[1]}] = w{ins[0]}")
        elif op in _PY_OPS:
            template, needs = _PY_OPS[op]
            lines.append(f"w{outs[0]} = " + template.format(*(f"w{i}" for i in ins)))
            helpers += [h for h in needs if h not in helpers]
        else:
            raise ExportError(f"instruction {k} of the step Function is CasADi operation "
                              f"{_OP_NAMES.get(op, op)}, which the Python exporter does not translate "
                              f"(it handles {', '.join(sorted(_OP_NAMES[o] for o in PYTHON_OPERATIONS))})")
    return lines, helpers


def _py_doc(text: str) -> str:
    """Text that is safe inside a triple-quoted docstring."""
    return text.replace("\\", "\\\\").replace('"""', '\\"\\"\\"')


def _py_index(title: str, notes: list[str], symbol: str) -> str:
    lines = [title]
    lines += [f"    {symbol}[{i}]  {note}" for i, note in enumerate(notes)] or ["    (none)"]
    return "\n".join(lines)


def _python_module(info: ExportInfo, fn: ca.Function, body: list[str], helpers: list[Callable]) -> str:
    units = info["units"]
    nx, nqe, nz = len(info["state"]), len(info["eliminated"]), len(info["controller_state"])
    nparam, nu = len(info["parameters"]), len(info["inputs"])
    p_notes = [f"{name} = {v!r} {units.get(name, '')}".rstrip() for name, v in zip(info["parameters"], info["p_default"])]
    z_notes = [f"{name}, {v!r} at the operating point" for name, v in zip(info["controller_state"], info["z0"])]
    tables = "\n\n".join([
        _py_index(f"State x (NX = {nx}):", info["state"], "x"),
        _py_index(f"Eliminated coordinates qe (NQE = {nqe}):", info["eliminated"], "qe"),
        _py_index(f"Controller state z (NZ = {nz}), value at the operating point (Z0):", z_notes, "z"),
        _py_index(f"Parameters p (NP = {nparam}), defaults (P_DEFAULT) and units:", p_notes, "p"),
        _py_index(f"Inputs u (NU = {nu}):", info["inputs"], "u"),
    ])
    doc = _py_doc(f"""\
USMC tracking controller, design {info['design']} (model {info['model']}): standalone Python.

Generated by usmc from its CasADi step Function ({fn.n_instructions()} instructions after
common-subexpression elimination, CasADi {ca.__version__}); do not edit.  Needs numpy only: the
arithmetic is the Function's instructions on Python floats, with C's results for division
by zero, log(0), overflow.

    u, z_next, status = usmc_step(t, x, qe, z, p)

once per sample period DT = {info['dt']!r} s, then z = z_next.  status: STATUS_OK (0);
STATUS_SINGULAR (1), the underactuation solve is singular, u = 0, z_next = z;
STATUS_NOT_FINITE (2), an input or output is not finite, u = 0, z_next = z (0 if not
finite).  u and z_next are finite in every case.  SI units throughout.

{tables}
""")
    helper_source = "".join("\n\n\n" + inspect.getsource(h).strip() for h in helpers)
    outputs = "\n".join(f"    res{i} = [0.0] * {fn.nnz_out(i)}" for i in range(fn.n_out()))
    statements = "\n".join("    " + line for line in body)
    returns = ", ".join(f"res{i}" for i in range(fn.n_out()))
    args = ", ".join(f"arg{i}" for i in range(fn.n_in()))
    return f'''\
"""{doc}"""

import math

import numpy as np

MODEL = {info['model']!r}
DESIGN = {info['design']!r}
DT = {info['dt']!r}
NX, NQE, NZ, NP, NU = {nx}, {nqe}, {nz}, {nparam}, {nu}
STATE_NAMES = {tuple(info['state'])!r}
ELIMINATED_NAMES = {tuple(info['eliminated'])!r}
CONTROLLER_STATE_NAMES = {tuple(info['controller_state'])!r}
PARAMETER_NAMES = {tuple(info['parameters'])!r}
PARAMETER_UNITS = {dict(units)!r}
INPUT_NAMES = {tuple(info['inputs'])!r}
P_DEFAULT = {tuple(info['p_default'])!r}
X0 = {tuple(info['x0'])!r}
Z0 = {tuple(info['z0'])!r}
STATUS_OK, STATUS_SINGULAR, STATUS_NOT_FINITE = 0, 1, 2


def usmc_step(t, x, qe, z, p):
    """One controller sample (see the module docstring).

    Parameters
    ----------
    t : float
        Time in s.
    x, qe, z, p : array_like
        State (NX), eliminated coordinates (NQE), controller state (NZ), parameters (NP).

    Returns
    -------
    u : (NU,) ndarray
    z_next : (NZ,) ndarray
    status : int
    """
    u, z_next, status = _evaluate(_vector(t, 1, "t"), _vector(x, NX, "x"), _vector(qe, NQE, "qe"),
                                  _vector(z, NZ, "z"), _vector(p, NP, "p"))
    s = status[0]
    code = int(s) if 0.0 <= s < {_STATUS_LIMIT}.0 else STATUS_NOT_FINITE
    return np.array(u, dtype=float), np.array(z_next, dtype=float), code


def _vector(value, size, name):
    """The entries of value as a list of Python floats, checking the size."""
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.shape[0] != size:
        raise ValueError(f"{{name}} must have {{size}} entries, got {{a.shape[0]}}")
    return a.tolist()


def _evaluate({args}):
    """The step Function's instructions in order (w*: its work variables)."""
{outputs}
{statements}
    return {returns}{helper_source}
'''
