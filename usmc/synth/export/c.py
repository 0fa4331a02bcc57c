"""C99 export of the step Function: controller.h, controller.c and a fixed-rate harness.

Double precision by default; ``info["precision"] == "single"`` writes ``float`` throughout
(:mod:`usmc.synth.export.precision`).
"""

from __future__ import annotations

import re

import casadi as ca

from usmc.errors import ExportError
from usmc.synth.export.common import (
    _STATUS_LIMIT,
    CASADI_VERSION,
    GENERATED_NAME,
    Exporter,
    ExportInfo,
    register,
)
from usmc.synth.export.precision import c_float, single_precision_code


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
        single = _single(self.info)
        options = {
            "casadi_real": _real(self.info),
            "casadi_int": "int",
            "with_header": False,
            "with_export": False,
            "prefix": "usmc_cg",
            "static_aux": True,
        }
        generator = ca.CodeGenerator("controller", options)  # type: ignore[arg-type]
        generator.add(self.function)
        code = generator.dump()
        if single:
            code = single_precision_code(code)
        return {
            "controller.h": _c_header(self.info, self.function),
            "controller.c": _c_source(self.info, self.function, code, _work_sizes(code, GENERATED_NAME)),
            "controller_main.c": _c_main(self.info),
        }


def _work_sizes(code: str, name: str) -> dict[str, int]:
    """Sizes of arg, res, iw and w that the generated ``<name>_work`` reports."""
    start = code.find(f"int {name}_work(")
    found = dict(re.findall(r"\*sz_(arg|res|iw|w) = (\d+);", code[start : code.find("}", start)])) if start >= 0 else {}
    if set(found) != {"arg", "res", "iw", "w"}:
        raise ExportError(f"cannot read the work sizes from CasADi {CASADI_VERSION}'s generated {name}_work")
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


def _single(info: ExportInfo) -> bool:
    return info.get("precision", "double") == "single"


def _real(info: ExportInfo) -> str:
    """The C type of the export: ``double`` or ``float``."""
    return "float" if _single(info) else "double"


def _c_real(info: ExportInfo, value: float) -> str:
    """A literal of the export's type: exact double, or the nearest float with the f suffix."""
    return c_float(value) if _single(info) else _c_double(value)


def _c_idents(names: list[str], what: str) -> list[str]:
    """Macro suffixes for names (non-identifier characters become '_'), unique or an error."""
    idents = [re.sub(r"\W", "_", name, flags=re.ASCII) for name in names]
    for i, ident in enumerate(idents):
        if idents.index(ident) != i:
            raise ExportError(
                f"{what} names {names[idents.index(ident)]!r} and {names[i]!r} both become C macro "
                f"suffix {ident!r}; rename one"
            )
    return idents


def _c_array_param(const: bool, name: str, size_macro: str, size: int, real: str = "double") -> str:
    """``const double x[USMC_NX]``, or a pointer when the size is 0."""
    qualifier = "const " if const else ""
    return f"{qualifier}{real} {name}[{size_macro}]" if size else f"{qualifier}{real} *{name}"


def _c_prototype(info: ExportInfo) -> str:
    nx, nqe, nz = len(info["state"]), len(info["eliminated"]), len(info["controller_state"])
    nparam, nu = len(info["parameters"]), len(info["inputs"])
    real = _real(info)
    params = [
        f"{real} t",
        _c_array_param(True, "x", "USMC_NX", nx, real),
        _c_array_param(True, "qe", "USMC_NQE", nqe, real),
        _c_array_param(True, "z_in", "USMC_NZ", nz, real),
        _c_array_param(True, "p", "USMC_NP", nparam, real),
        _c_array_param(False, "u", "USMC_NU", nu, real),
        _c_array_param(False, "z_out", "USMC_NZ", nz, real),
    ]
    return "int usmc_step(" + ", ".join(params[:4]) + ",\n              " + ", ".join(params[4:]) + ")"


def _c_index_block(prefix: str, title: str, names: list[str], notes: list[str]) -> str:
    lines = [f"/* {_c_comment(title)} */"]
    if not names:
        lines.append("/*   (none) */")
    for i, (ident, note) in enumerate(zip(_c_idents(names, title), notes)):
        lines.append(f"#define {prefix}{ident} {i}  /* {_c_comment(note)} */")
    return "\n".join(lines)


def _c_initialiser(values: list[float], info: ExportInfo | None = None) -> str:
    """``{ v0, v1, ... }``; ``{ 0.0 }`` for none (arrays are declared USMC_DIM(n) >= 1 long)."""
    single = info is not None and _single(info)
    lit = c_float if single else _c_double
    return "{ " + (", ".join(lit(v) for v in values) or ("0.0f" if single else "0.0")) + " }"


def _c_header(info: ExportInfo, fn: ca.Function) -> str:
    units = info["units"]
    real, precision = _real(info), info.get("precision", "double")
    libm = ", sinf/cosf/sqrtf" if _single(info) else ""
    nx, nqe, nz = len(info["state"]), len(info["eliminated"]), len(info["controller_state"])
    nparam, nu = len(info["parameters"]), len(info["inputs"])
    p_notes = [
        f"{name} = {_c_double(v)} {units.get(name, '')}".rstrip()
        for name, v in zip(info["parameters"], info["p_default"])
    ]
    z_notes = [
        f"{name}, {_c_double(v)} at the operating point" for name, v in zip(info["controller_state"], info["z0"])
    ]
    return f"""\
/*
 * controller.h - USMC tracking controller, design {_c_comment(info["design"])} (model {_c_comment(info["model"])}).
 *
 * Generated by usmc from its CasADi step Function ({fn.n_instructions()} instructions after common-
 * subexpression elimination) with the CasADi {CASADI_VERSION} code generator.  Do not edit;
 * regenerate with usmc synthesize.
 *
 * Call usmc_step() once per sample period USMC_DT (s).  C99, no heap allocation, reentrant
 * (work arrays live on the caller's stack).  Compile controller.c with this header; link -lm.
 *
 *     const {real} p[USMC_DIM(USMC_NP)] = USMC_P_DEFAULT;
 *     {real} z[USMC_DIM(USMC_NZ)] = ...;          (the controller state, see USMC_Z_*)
 *     {real} u[USMC_NU];
 *     every USMC_DT seconds:
 *         read x (USMC_X_*) and qe (USMC_QE_*), then
 *         status = usmc_step(t, x, qe, z, p, u, z);    (z_out may alias z_in)
 *         write u to the actuator (USMC_U_UNIT; 0 unless status == USMC_STATUS_OK)
 *
 * Precision: {precision} ({real} state, parameters, constants and arithmetic{libm}).
 * All quantities are in SI units (m, rad, s, kg, N, N m) unless a parameter says otherwise.
 */
#ifndef USMC_CONTROLLER_H
#define USMC_CONTROLLER_H

#ifdef __cplusplus
extern "C" {{
#endif

#define USMC_MODEL {_c_string(info["model"])}
#define USMC_DESIGN {_c_string(info["design"])}
#define USMC_DT {_c_real(info, info["dt"])}  /* sample time in s */
#define USMC_RATE_HZ {_c_real(info, 1.0 / info["dt"])}  /* sample rate the loop was judged at */
#define USMC_SINGLE_PRECISION {int(_single(info))}  /* 1: float arithmetic throughout */
#define USMC_ACTUATOR {_c_string(info.get("actuator", "torque"))}  /* what u drives: torque, dc-motor or pwm */
#define USMC_U_UNIT {_c_string(info.get("command_unit", "N m"))}  /* unit of u: N m, 1 (duty in [-1, 1]) or counts */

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

{
        _c_index_block(
            "USMC_Z_",
            "Controller state z: index, name, value at the operating point",
            info["controller_state"],
            z_notes,
        )
    }

{_c_index_block("USMC_P_", "Parameters p: index, name = default value and unit", info["parameters"], p_notes)}
/* Initialiser of p with the defaults above: const {real} p[USMC_DIM(USMC_NP)] = USMC_P_DEFAULT; */
#define USMC_P_DEFAULT {_c_initialiser(info["p_default"], info)}
/* Initialiser of z at the operating point: {real} z[USMC_DIM(USMC_NZ)] = USMC_Z0; */
#define USMC_Z0 {_c_initialiser(info["z0"], info)}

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
    real = _real(info)
    zero, limit = ("0.0f", f"{_STATUS_LIMIT}.0f") if _single(info) else ("0.0", f"{_STATUS_LIMIT}.0")
    if nz:
        copy = (
            f"    {real} z_copy[USMC_NZ];  /* z_out may alias z_in: the generated code may write\n"
            "                                z_next before it has read all of z */\n"
            "    int i;\n"
        )
        fill = "    for (i = 0; i < USMC_NZ; ++i) z_copy[i] = z_in[i];\n"
        z_arg = "z_copy"
    else:
        copy = fill = ""
        z_arg = "z_in"
    return f"""\
/*
 * controller.c - USMC tracking controller, design {_c_comment(info["design"])} (model {_c_comment(info["model"])}):
 * the API of controller.h around CasADi's generated code for the step Function
 * ({fn.n_instructions()} instructions after common-subexpression elimination).  Generated by usmc
 * with CasADi {CASADI_VERSION}; do not edit.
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
#define USMC_SZ_ARG {work["arg"]}
#define USMC_SZ_RES {work["res"]}
#define USMC_SZ_IW {work["iw"]}
#define USMC_SZ_W {work["w"]}

{_c_prototype(info)}
{{
    const casadi_real *arg[USMC_SZ_ARG];
    casadi_real *res[USMC_SZ_RES];
    casadi_int iw[USMC_DIM(USMC_SZ_IW)];
    casadi_real w[USMC_DIM(USMC_SZ_W)];
{copy}    {real} status = ({real}) USMC_STATUS_NOT_FINITE;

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
    return (status >= {zero} && status < {limit}) ? (int) status : USMC_STATUS_NOT_FINITE;
}}
"""


def _c_main(info: ExportInfo) -> str:
    nqe = len(info["eliminated"])
    real = _real(info)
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
    static const {real} x[USMC_NX] = {_c_initialiser(info["x0"], info)};
    const {real} qe[USMC_DIM(USMC_NQE)] = {_c_initialiser([0.0] * nqe, info)};
    {real} z[USMC_DIM(USMC_NZ)] = {_c_initialiser(info["z0"], info)};
    const {real} p[USMC_DIM(USMC_NP)] = USMC_P_DEFAULT;
    {real} u[USMC_NU];
    long count[3] = {{0, 0, 0}};
    int k, i;

    printf("usmc controller %s (model %s): %d steps of %g s\\n", USMC_DESIGN, USMC_MODEL, STEPS, (double) USMC_DT);
    for (k = 0; k < STEPS; ++k) {{
        {real} t = ({real}) k * USMC_DT;
        int status = usmc_step(t, x, qe, z, p, u, z);
        count[status >= 0 && status <= 2 ? status : USMC_STATUS_NOT_FINITE] += 1;
        if (k % PRINT_EVERY == 0 || k == STEPS - 1) {{
            printf("step %d t %.17g status %d u", k, (double) t, status);
            for (i = 0; i < USMC_NU; ++i) {{
                printf(" %.17g", (double) u[i]);
            }}
            printf("\\n");
        }}
    }}
    printf("done: %d steps, ok %ld, singular %ld, not finite %ld\\n", STEPS, count[0], count[1], count[2]);
    return 0;
}}
"""
