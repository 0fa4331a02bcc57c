"""Exported controllers (C and standalone Python) against the CasADi step Function.

Generated code is tested by running it, never by reading it: the C is
compiled once per design (a ctypes shared object, the harness, a sanitizer build), the Python
module imported, and both are evaluated at seeded random and edge inputs and along a closed
loop, against the CasADi Function they were generated from: equal to 1e-12 relative
(|a - b| <= 1e-12 max(1, |b|)), the same nan and infinities, the same status codes.
"""

from __future__ import annotations

import ctypes
import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from usmc.synth.design.loader import builtin_designs, load_design
from usmc.synth.export import (
    EXPORTERS,
    PYTHON_OPERATIONS,
    CExporter,
    ExportError,
    PythonExporter,
    export_info,
    hardware_step,
    render_all,
)
from usmc.synth.law.controller import step_function
from usmc.synth.pipeline import synthesize

DT = 0.01
RTOL = 1e-12
N_RANDOM = 1000
N_LOOP = 200
HARNESS_STEPS = 1000
DESIGNS = builtin_designs()
CC = shutil.which("cc")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-Wpedantic", "-O2"]
SANITIZE = [
    "-std=c99",
    "-O0",
    "-g",
    "-fno-omit-frame-pointer",
    "-fsanitize=address,undefined",
    "-fno-sanitize-recover=all",
]
SANITIZER_ENV = {"ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"}
FILES = {"controller.c", "controller.h", "controller.py", "controller_main.c"}


def compiler(fn):
    """Mark a test as needing the C compiler and skip it when there is none."""
    return pytest.mark.compiler(pytest.mark.skipif(CC is None, reason="no C compiler (cc)")(fn))


# --------------------------------------------------------------------------- helpers


def assert_same(actual, expected, what: str, signed_zeros: bool = False) -> None:
    """Equal to RTOL relative, with the same nan positions and the same infinities (and with
    ``signed_zeros`` the same sign wherever the expected value is a zero)."""
    a = np.asarray(actual, dtype=float).ravel()
    b = np.asarray(expected, dtype=float).ravel()
    assert a.shape == b.shape, f"{what}: shape {a.shape} != {b.shape}"
    if signed_zeros:
        zero = b == 0.0
        assert np.array_equal(np.signbit(a[zero]), np.signbit(b[zero])), f"{what}: signs of zeros differ"
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    assert np.array_equal(nan_a, nan_b), f"{what}: nan at {np.where(nan_a)[0]} vs {np.where(nan_b)[0]}"
    a, b = a[~nan_b], b[~nan_b]
    inf = np.isinf(b)
    assert np.array_equal(a[inf], b[inf]), f"{what}: infinities {a[inf]} != {b[inf]}"
    a, b = a[~inf], b[~inf]
    err = np.abs(a - b) / np.maximum(1.0, np.abs(b))
    assert not np.any(err > RTOL), f"{what}: max relative error {np.max(err):.3g} ({a} vs {b})"


def casadi_step(function: ca.Function):
    """The Function as step(t, x, qe, z, p) -> (u, z_next, status) on numpy arrays."""

    def step(t, x, qe, z, p):
        u, z_next, status = function(t, x, qe, z, p)
        return np.array(u, dtype=float).ravel(), np.array(z_next, dtype=float).ravel(), int(float(status))

    return step


class CStep:
    """``usmc_step`` of a compiled controller shared object, called through ctypes."""

    def __init__(self, path: Path, nu: int, nz: int):
        self.fn = ctypes.CDLL(str(path)).usmc_step
        self.fn.restype = ctypes.c_int
        self.fn.argtypes = [ctypes.c_double] + [ctypes.POINTER(ctypes.c_double)] * 6
        self.nu, self.nz = nu, nz

    def __call__(self, t, x, qe, z, p):
        ins = [np.ascontiguousarray(v, dtype=float) for v in (x, qe, z, p)]
        u, z_next = np.zeros(self.nu), np.zeros(self.nz)
        ptr = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        status = self.fn(float(t), *map(ptr, ins), ptr(u), ptr(z_next))
        return u, z_next, status


@dataclass
class Exported:
    """One design's step Function, metadata, rendered files and imported controller.py."""

    design: str
    syn: object
    function: ca.Function
    info: dict
    files: dict
    folder: Path
    python: object
    builds: dict = field(default_factory=dict)

    @property
    def sizes(self) -> tuple[int, int, int, int, int]:
        i = self.info
        return (
            len(i["state"]),
            len(i["eliminated"]),
            len(i["controller_state"]),
            len(i["parameters"]),
            len(i["inputs"]),
        )


def import_file(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def random_inputs(ex: Exported, count: int, seed: int) -> list[tuple]:
    """Seeded inputs around the design's operating point, parameters within +-25 %."""
    rng = np.random.default_rng(seed)
    nx, nqe, nz, nparam, _ = ex.sizes
    n = nx // 2
    z0, p0 = np.array(ex.info["z0"]), np.array(ex.info["p_default"])
    out = []
    for _ in range(count):
        x = np.r_[rng.uniform(-np.pi, np.pi, n), rng.uniform(-5.0, 5.0, n)]
        z = z0 + rng.normal(0.0, 0.2, nz) * np.maximum(1.0, np.abs(z0))
        out.append((rng.uniform(0.0, 20.0), x, rng.uniform(-5.0, 5.0, nqe), z, p0 * rng.uniform(0.8, 1.25, nparam)))
    return out


def edge_inputs(ex: Exported) -> tuple[list[tuple], list[tuple]]:
    """(finite edge cases, inputs with one non-finite entry).

    Finite: each coordinate at +-pi/2, zero rates, 1e300 and -1e300 everywhere in each
    argument, 1e150 states, zero parameters, t = 1e300.  Non-finite: nan, inf, -inf in each
    entry of each argument in turn.
    """
    nx, nqe, nz, _, _ = ex.sizes
    base = [0.0, np.array(ex.info["x0"]), np.zeros(nqe), np.array(ex.info["z0"]), np.array(ex.info["p_default"])]

    def with_(slot, value):
        args = [a.copy() if isinstance(a, np.ndarray) else a for a in base]
        args[slot] = value
        return tuple(args)

    finite = [tuple(base), with_(0, 1e300), with_(1, np.full(nx, 1e150)), with_(4, np.zeros_like(base[4]))]
    for i in range(nx // 2):
        for angle in (np.pi / 2, -np.pi / 2):
            x = base[1].copy()
            x[i] = angle
            finite.append(with_(1, x))
    rng = np.random.default_rng(7)
    finite.append(with_(1, np.r_[rng.uniform(-1.5, 1.5, nx // 2), np.zeros(nx // 2)]))
    for slot in range(1, 5):
        for huge in (1e300, -1e300):
            finite.append(with_(slot, np.full_like(base[slot], huge)))
    non_finite = []
    for value in (np.nan, np.inf, -np.inf):
        non_finite.append(with_(0, value))
        for slot in range(1, 5):
            for i in range(len(base[slot])):
                v = base[slot].copy()
                v[i] = value
                non_finite.append(with_(slot, v))
    return finite, non_finite


def all_inputs(ex: Exported) -> list[tuple]:
    finite, non_finite = edge_inputs(ex)
    return random_inputs(ex, N_RANDOM, seed=2024) + finite + non_finite


def casadi_outputs(function: ca.Function, points: list[tuple]) -> list[tuple]:
    """The Function at every point, in one batched call (``Function.map``)."""
    columns = [np.column_stack([np.atleast_1d(np.asarray(args[i], dtype=float)) for args in points]) for i in range(5)]
    u, z_next, status = (np.array(v, dtype=float) for v in function.map(len(points))(*columns))
    return [(u[:, k], z_next[:, k], int(status[0, k])) for k in range(len(points))]


def compare_at(step, function: ca.Function, points, what: str, signed_zeros: bool = False) -> None:
    """step and the Function agree at every point (status, u, z_next)."""
    for k, (args, want) in enumerate(zip(points, casadi_outputs(function, points))):
        got = step(*args)
        assert got[2] == want[2], f"{what}, point {k}: status {got[2]} != {want[2]} at {args}"
        assert_same(got[0], want[0], f"{what}, point {k}: u", signed_zeros)
        assert_same(got[1], want[1], f"{what}, point {k}: z_next", signed_zeros)


def closed_loop(step, ex: Exported, steps: int = N_LOOP) -> list[tuple]:
    """z fed back, x and qe advanced by explicit Euler steps of the plant model's dynamics."""
    design = ex.syn.design
    model = design.model
    funcs = model.dynamics.functions
    p_plant = model.p_vector()
    initial = design.simulation.get("initial", {})
    x = model.state_vector({k: v for k, v in initial.items() if k in model.state})
    qe = np.array([initial.get(c, 0.0) for c in model.eliminated], dtype=float)
    z = np.array(ex.info["z0"])
    p = np.array(ex.info["p_default"])
    n = model.n
    out = []
    for k in range(steps):
        u, z_next, status = step(k * DT, x, qe, z, p)
        out.append((x.copy(), u, z_next, status))
        x_dot = np.array(funcs["f"](x, u, p_plant), dtype=float).ravel()
        if model.eliminated:
            qe = qe + DT * np.array(funcs["qe_dot"](x[:n], x[n:], p_plant), dtype=float).ravel()
        x = x + DT * x_dot
        z = z_next
    return out


def compare_loops(got: list[tuple], want: list[tuple], what: str) -> None:
    for k, ((xg, ug, zg, sg), (xw, uw, zw, sw)) in enumerate(zip(got, want)):
        assert sg == sw, f"{what}, step {k}: status {sg} != {sw}"
        assert_same(xg, xw, f"{what}, step {k}: x")
        assert_same(ug, uw, f"{what}, step {k}: u")
        assert_same(zg, zw, f"{what}, step {k}: z_next")


# A sanitizer-built driver: reads t, x, qe, z, p per line from stdin and prints status, u,
# z_next, once with z_out separate and once updated in place (z_out == z_in).
DRIVER = r"""
#include <stdio.h>
#include "controller.h"

static int read_vec(double *v, int n) {
    int i;
    for (i = 0; i < n; ++i) if (scanf("%lf", &v[i]) != 1) return 0;
    return 1;
}

static void print_vec(const double *v, int n) {
    int i;
    for (i = 0; i < n; ++i) printf(" %.17g", v[i]);
}

int main(void) {
    double t, x[USMC_NX], qe[USMC_DIM(USMC_NQE)], z[USMC_DIM(USMC_NZ)], p[USMC_DIM(USMC_NP)];
    double u[USMC_NU], z_next[USMC_DIM(USMC_NZ)];
    while (scanf("%lf", &t) == 1 && read_vec(x, USMC_NX) && read_vec(qe, USMC_NQE) && read_vec(z, USMC_NZ)
           && read_vec(p, USMC_NP)) {
        int status = usmc_step(t, x, qe, z, p, u, z_next);
        printf("%d", status);
        print_vec(u, USMC_NU);
        print_vec(z_next, USMC_NZ);
        status = usmc_step(t, x, qe, z, p, u, z);
        printf(" %d", status);
        print_vec(u, USMC_NU);
        print_vec(z, USMC_NZ);
        printf("\n");
    }
    return 0;
}
"""


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)


def _build(ex: Exported) -> dict:
    """Compile one design: strict objects, shared object, harness, sanitizer driver."""
    d = ex.folder
    builds = {
        "controller.c": _run([CC, *STRICT, "-fPIC", "-c", "controller.c", "-o", "controller.o"], d),
        "controller_main.c": _run([CC, *STRICT, "-c", "controller_main.c", "-o", "controller_main.o"], d),
    }
    if builds["controller.c"].returncode == 0:
        builds["so"] = _run([CC, "-shared", "controller.o", "-lm", "-o", "libcontroller.so"], d)
        if builds["controller_main.c"].returncode == 0:
            builds["harness"] = _run([CC, "controller.o", "controller_main.o", "-lm", "-o", "controller_main"], d)
    (d / "driver.c").write_text(DRIVER)
    builds["sanitized"] = _run([CC, *SANITIZE, "driver.c", "controller.c", "-lm", "-o", "driver_sanitized"], d)
    return builds


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> dict[str, Exported]:
    out = {}
    for name in DESIGNS:
        syn = synthesize(load_design(name))
        files = render_all(syn, DT)
        folder = tmp_path_factory.mktemp(f"export-{name}")
        for fname, content in files.items():
            (folder / fname).write_text(content)
        module = import_file(folder / "controller.py", f"usmc_exported_{name.replace('-', '_')}")
        step = hardware_step(syn.design, step_function(syn, DT))  # the export's u: what the actuator takes
        out[name] = Exported(name, syn, step, export_info(syn, DT), files, folder, module)
    return out


@pytest.fixture(scope="module")
def built(exported) -> dict[str, Exported]:
    """Every design compiled once, in parallel (the compile results are kept for the tests)."""
    if CC is None:
        pytest.skip("no C compiler (cc)")
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        for ex, builds in zip(exported.values(), pool.map(_build, exported.values())):
            ex.builds = builds
    return exported


def _built_ok(ex: Exported, *keys: str) -> None:
    for key in keys:
        result = ex.builds.get(key)
        assert result is not None, f"{ex.design}: {key} was not built (an earlier compile failed)"
        assert result.returncode == 0, f"{ex.design}: building {key} failed:\n{result.stderr}"


# --------------------------------------------------------------------------- registry and files


def test_registry_renders_the_cli_files(exported):
    assert set(EXPORTERS) == {"c", "python"}
    assert EXPORTERS["c"] is CExporter and EXPORTERS["python"] is PythonExporter
    for ex in exported.values():
        assert set(ex.files) == FILES
        assert all(ex.files[k].strip() for k in FILES)


def test_render_is_pure_and_write_writes_it(exported, tmp_path):
    ex = exported["segbot-hw"]
    for name, cls in EXPORTERS.items():
        exporter = cls(ex.function, ex.info)
        first = exporter.render()
        assert exporter.render() == first
        assert not (tmp_path / name).exists()
        folder = exporter.write(tmp_path / name)
        assert {p.name: p.read_text() for p in folder.iterdir()} == first


# --------------------------------------------------------------------------- Python


@pytest.mark.parametrize("design", DESIGNS)
def test_python_matches_casadi(exported, design):
    ex = exported[design]
    compare_at(ex.python.usmc_step, ex.function, all_inputs(ex), f"{design} python")


@pytest.mark.parametrize("design", DESIGNS)
def test_python_closed_loop_matches_casadi(exported, design):
    ex = exported[design]
    compare_loops(
        closed_loop(ex.python.usmc_step, ex), closed_loop(casadi_step(ex.function), ex), f"{design} python loop"
    )


def test_python_module_constants(exported):
    for ex in exported.values():
        mod, info = ex.python, ex.info
        assert (mod.NX, mod.NQE, mod.NZ, mod.NP, mod.NU) == ex.sizes
        assert mod.STATE_NAMES == tuple(info["state"]) and mod.INPUT_NAMES == tuple(info["inputs"])
        assert mod.PARAMETER_NAMES == tuple(info["parameters"])
        assert mod.CONTROLLER_STATE_NAMES == tuple(info["controller_state"])
        assert mod.P_DEFAULT == tuple(info["p_default"]) and mod.DT == DT


STANDALONE = r"""
import json, sys, warnings
sys.modules["casadi"] = None          # any import of casadi now raises ImportError
warnings.simplefilter("error")        # and any numpy or Python warning fails
sys.path.insert(0, sys.argv[1])
import controller
points = json.loads(sys.stdin.read())
out = []
for t, x, qe, z, p in points:
    u, z_next, status = controller.usmc_step(t, x, qe, z, p)
    out.append([u.tolist(), z_next.tolist(), status])
assert sys.modules["casadi"] is None
print(json.dumps(out))
"""


@pytest.mark.parametrize("design", ["segbot-hw", "cart-pole-adaptive"])
def test_python_runs_without_casadi(exported, design):
    ex = exported[design]
    finite, non_finite = edge_inputs(ex)
    points = random_inputs(ex, 50, seed=5) + finite + non_finite
    payload = json.dumps([[float(t), *(np.asarray(v, float).tolist() for v in rest)] for t, *rest in points])
    run = subprocess.run(
        [sys.executable, "-I", "-c", STANDALONE, str(ex.folder)],
        input=payload,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    for k, (want, (u, z_next, status)) in enumerate(zip(casadi_outputs(ex.function, points), json.loads(run.stdout))):
        assert status == want[2], f"point {k}: status {status} != {want[2]}"
        assert_same(u, want[0], f"point {k}: u")
        assert_same(z_next, want[1], f"point {k}: z_next")


def test_python_rejects_wrong_sizes(exported):
    mod = exported["segbot-hw"].python
    with pytest.raises(ValueError, match="x must have 6 entries, got 5"):
        mod.usmc_step(0.0, np.zeros(5), np.zeros(2), [], mod.P_DEFAULT)


# --------------------------------------------------------------------------- C


@compiler
@pytest.mark.parametrize("design", DESIGNS)
def test_c_compiles_warning_free(built, design):
    """cc -std=c99 -Wall -Wextra -Werror -Wpedantic -O2 -c: no diagnostics at all."""
    ex = built[design]
    for name in ("controller.c", "controller_main.c"):
        result = ex.builds[name]
        assert result.returncode == 0 and not result.stderr.strip(), f"{design} {name}:\n{result.stderr}"


@compiler
@pytest.mark.parametrize("design", DESIGNS)
def test_c_matches_casadi(built, design):
    ex = built[design]
    _built_ok(ex, "so")
    step = CStep(ex.folder / "libcontroller.so", ex.sizes[4], ex.sizes[2])
    compare_at(step, ex.function, all_inputs(ex), f"{design} C")


@compiler
@pytest.mark.parametrize("design", DESIGNS)
def test_c_closed_loop_matches_casadi(built, design):
    ex = built[design]
    _built_ok(ex, "so")
    step = CStep(ex.folder / "libcontroller.so", ex.sizes[4], ex.sizes[2])
    compare_loops(closed_loop(step, ex), closed_loop(casadi_step(ex.function), ex), f"{design} C loop")


def _run_sanitized(ex: Exported, points: list[tuple]) -> list[list[float]]:
    _built_ok(ex, "sanitized")
    text = "\n".join(" ".join(repr(float(v)) for v in np.r_[t, x, qe, z, p]) for t, x, qe, z, p in points)
    run = subprocess.run(
        [str(ex.folder / "driver_sanitized")],
        input=text + "\n",
        capture_output=True,
        text=True,
        env={**os.environ, **SANITIZER_ENV},
        timeout=120,
    )
    assert run.returncode == 0 and "runtime error" not in run.stderr and "Sanitizer" not in run.stderr, (
        f"{ex.design}: sanitizer report:\n{run.stderr}"
    )
    rows = [[float(v) for v in line.split()] for line in run.stdout.splitlines()]
    assert len(rows) == len(points)
    return rows


def _split_row(row: list[float], nu: int, nz: int) -> tuple:
    half = 1 + nu + nz
    return tuple((int(r[0]), r[1 : 1 + nu], r[1 + nu :]) for r in (row[:half], row[half:]))


@compiler
@pytest.mark.parametrize("design", DESIGNS)
def test_c_sanitizers_clean(built, design):
    """-fsanitize=address,undefined: no report at random and edge inputs, results unchanged,
    and updating z in place (z_out == z_in) gives the same as a separate z_out."""
    ex = built[design]
    finite, non_finite = edge_inputs(ex)
    points = random_inputs(ex, 100, seed=3) + finite + non_finite
    _, _, nz, _, nu = ex.sizes
    for k, (want, row) in enumerate(zip(casadi_outputs(ex.function, points), _run_sanitized(ex, points))):
        for label, (status, u, z_next) in zip(("z_out separate", "z in place"), _split_row(row, nu, nz)):
            assert status == want[2], f"point {k} ({label}): status {status} != {want[2]}"
            assert_same(u, want[0], f"point {k} ({label}): u")
            assert_same(z_next, want[1], f"point {k} ({label}): z_next")


@compiler
@pytest.mark.parametrize("design", DESIGNS)
def test_c_non_finite_input_gives_status_2_and_finite_outputs(built, design):
    """The status contract, on the sanitizer build: nan or +-inf in any input entry gives
    status 2 and finite u and z_next; every finite edge case gives finite outputs."""
    ex = built[design]
    finite, non_finite = edge_inputs(ex)
    _, _, nz, _, nu = ex.sizes
    points = finite + non_finite
    for k, row in enumerate(_run_sanitized(ex, points)):
        for status, u, z_next in _split_row(row, nu, nz):
            assert np.all(np.isfinite(u)) and np.all(np.isfinite(z_next)), (
                f"{design}: outputs u = {u}, z_next = {z_next} (status {status}) at input {points[k]}"
            )
            if k >= len(finite):
                assert status == 2, f"{design}: non-finite input {points[k]} gave status {status}"


@compiler
@pytest.mark.parametrize("design", DESIGNS)
def test_c_harness_runs(built, design):
    """controller_main: 1000 steps at 100 Hz, x held at the operating point, z fed back;
    its printed status and u equal the same loop on the CasADi Function."""
    ex = built[design]
    _built_ok(ex, "harness")
    run = subprocess.run([str(ex.folder / "controller_main")], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[-1].startswith(f"done: {HARNESS_STEPS} steps")
    printed = {}
    for line in lines:
        if line.startswith("step "):
            words = line.split()
            printed[int(words[1])] = (float(words[3]), int(words[5]), [float(v) for v in words[7:]])
    assert set(printed) == set(range(0, HARNESS_STEPS, 100)) | {HARNESS_STEPS - 1}
    reference = casadi_step(ex.function)
    x, qe = np.array(ex.info["x0"]), np.zeros(ex.sizes[1])
    z, p = np.array(ex.info["z0"]), np.array(ex.info["p_default"])
    for k in range(HARNESS_STEPS):
        u, z, status = reference(k * DT, x, qe, z, p)
        if k in printed:
            t, s, u_c = printed[k]
            assert t == k * DT and s == status, f"step {k}: t {t}, status {s} != {status}"
            assert_same(u_c, u, f"{design} harness step {k}: u")


@compiler
def test_c_work_sizes_cover_the_generated_code(built, tmp_path):
    """The USMC_SZ_* macros equal what the generated usmc_cg_step_work reports."""
    ex = built["segbot-hw"]
    _built_ok(ex, "so")
    lib = ctypes.CDLL(str(ex.folder / "libcontroller.so"))
    sizes = [ctypes.c_int() for _ in range(4)]
    assert lib.usmc_cg_step_work(*map(ctypes.byref, sizes)) == 0
    probe = tmp_path / "probe.c"
    probe.write_text(
        '#include <stdio.h>\n#include "controller.c"\n'
        'int main(void) { printf("%d %d %d %d", USMC_SZ_ARG, USMC_SZ_RES, USMC_SZ_IW, USMC_SZ_W); '
        "return 0; }\n"
    )
    build = _run([CC, "-std=c99", f"-I{ex.folder}", str(probe), "-lm", "-o", str(tmp_path / "probe")], tmp_path)
    assert build.returncode == 0, build.stderr
    macros = [int(v) for v in _run([str(tmp_path / "probe")], tmp_path).stdout.split()]
    assert macros == [s.value for s in sizes]


# --------------------------------------------------------------------------- every operation


def toy_function() -> tuple[ca.Function, dict]:
    """A step-shaped Function using every operation the Python exporter translates.

    x = (a, b), qe empty, z = (c), p = (e); u has one entry per operation (and a structural
    zero, so that the exporters must densify it).  fmin and fmax compare a with b + 1/4: the
    sign of the zero they return for +0 against -0 is unspecified in C99, and CasADi's virtual
    machine and gcc's code differ there.
    """
    t, x, qe, z, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("qe", 0), ca.SX.sym("z", 1), ca.SX.sym("p", 1)
    a, b = x[0], x[1]
    ops = [
        a + b,
        a - b,
        a * b,
        a / b,
        -a,
        a + a,
        a * a,
        1 / a,
        ca.fabs(a),
        ca.sign(a),
        ca.sqrt(a),
        ca.exp(a),
        ca.expm1(a),
        ca.log(a),
        ca.log1p(a),
        a**b,
        a**-0.5,
        a**3.5,
        ca.sin(a),
        ca.cos(a),
        ca.tan(a),
        ca.asin(a),
        ca.acos(a),
        ca.atan(a),
        ca.atan2(a, b),
        ca.sinh(a),
        ca.cosh(a),
        ca.tanh(a),
        ca.asinh(a),
        ca.acosh(a),
        ca.atanh(a),
        ca.erf(a),
        ca.hypot(a, b),
        ca.floor(a),
        ca.ceil(a),
        ca.fmod(a, b),
        ca.remainder(a, b),
        ca.copysign(a, b),
        ca.fmin(a, b + 0.25),
        ca.fmax(a, b + 0.25),
        a < b,
        a <= b,
        a == b,
        a != b,
        ca.logic_not(a),
        ca.logic_and(a, b),
        ca.logic_or(a, b),
        ca.if_else(a < b, a, b),
        ca.if_else(a, b, 0),
        ca.SX(1, 1),
    ]
    u = ca.vertcat(*ops)
    f = ca.Function(
        "toy",
        [t, x, qe, z, p],
        [u, z + t * p, ca.if_else(a < b, 1, 0)],
        ["t", "x", "qe", "z", "p"],
        ["u", "z_next", "status"],
    )
    info = dict(
        model="toy",
        design="toy",
        dt=DT,
        state=["a", "b"],
        eliminated=[],
        controller_state=["c"],
        parameters=["e"],
        p_default=[1.0],
        units={"e": "1"},
        inputs=[f"op{i}" for i in range(len(ops))],
        x0=[0.0, 0.0],
        z0=[0.0],
    )
    return f, info


def toy_points() -> list[tuple]:
    special = [
        0.0,
        -0.0,
        0.5,
        -0.5,
        1.0,
        -1.0,
        2.0,
        -3.0,
        1e300,
        -1e300,
        1e-310,
        710.0,
        -745.5,
        math.inf,
        -math.inf,
        math.nan,
    ]
    rng = np.random.default_rng(11)
    pairs = [(a, b) for a in special for b in special] + [tuple(v) for v in rng.normal(0.0, 3.0, (300, 2))]
    return [(rng.uniform(0, 5), np.array(ab), np.zeros(0), rng.normal(size=1), rng.normal(size=1)) for ab in pairs]


def test_toy_uses_every_translated_operation():
    f, _ = toy_function()
    assert {f.instruction_id(k) for k in range(f.n_instructions())} == set(PYTHON_OPERATIONS)


def test_python_every_operation_matches_casadi(tmp_path):
    f, info = toy_function()
    PythonExporter(f, info).write(tmp_path / "toy")
    module = import_file(tmp_path / "toy" / "controller.py", "usmc_exported_toy")
    compare_at(module.usmc_step, f, toy_points(), "toy python", signed_zeros=True)


@compiler
def test_c_every_operation_matches_casadi(tmp_path):
    f, info = toy_function()
    folder = CExporter(f, info).write(tmp_path / "toy")
    build = _run([CC, *STRICT, "-fPIC", "-shared", "controller.c", "-lm", "-o", "libcontroller.so"], folder)
    assert build.returncode == 0 and not build.stderr.strip(), build.stderr
    step = CStep(folder / "libcontroller.so", len(info["inputs"]), 1)
    compare_at(step, f, toy_points(), "toy C", signed_zeros=True)


# --------------------------------------------------------------------------- errors


def test_unsupported_operations_are_named():
    t, x, qe, z, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("qe", 0), ca.SX.sym("z", 1), ca.SX.sym("p", 1)
    _, info = toy_function()
    info = dict(info, inputs=["op0"])
    f = ca.Function("f", [t, x, qe, z, p], [ca.erfinv(x[0]), z, ca.SX(0)])
    with pytest.raises(ExportError, match="OP_ERFINV"):
        PythonExporter(f, info).render()
    s = ca.SX.sym("s")
    inner = ca.Function("inner", [s], [ca.sin(s)], {"never_inline": True})
    f = ca.Function("f", [t, x, qe, z, p], [inner(x[0]), z, ca.SX(0)])
    with pytest.raises(ExportError, match="OP_CALL"):
        PythonExporter(f, info).render()


def test_bad_functions_and_metadata_are_rejected():
    f, info = toy_function()
    with pytest.raises(ExportError, match="needs inputs .* has 4 inputs"):
        CExporter(ca.Function("g", f.sx_in()[:4], [ca.SX(0)] * 3), info)
    with pytest.raises(ExportError, match=r"input 1 \(x\) has 2 entries, the metadata names 3"):
        PythonExporter(f, dict(info, state=["a", "b", "c"], x0=[0.0] * 3))
    with pytest.raises(ExportError, match="lacks dt"):
        PythonExporter(f, {k: v for k, v in info.items() if k != "dt"})
    with pytest.raises(ExportError, match="both become C macro suffix 'q_1'"):
        CExporter(f, dict(info, state=["q:1", "q_1"])).render()


def test_mx_functions_are_expanded(tmp_path):
    f, info = toy_function()
    args = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    mx = ca.Function("toy_mx", args, f.call(args), f.name_in(), f.name_out())
    exporter = PythonExporter(mx, info)
    assert exporter.function.is_a("SXFunction")
    exporter.write(tmp_path / "mx")
    module = import_file(tmp_path / "mx" / "controller.py", "usmc_exported_toy_mx")
    compare_at(module.usmc_step, f, toy_points()[::7], "toy MX python")


def test_unexportable_functions_are_rejected():
    _, info = toy_function()
    info = dict(info, inputs=["u0", "u1"])
    t, x, qe, z, p = (ca.MX.sym(n, k) for n, k in (("t", 1), ("x", 2), ("qe", 0), ("z", 1), ("p", 1)))
    A = ca.vertcat(ca.horzcat(x[0], x[1]), ca.horzcat(t, x[0]))
    solve = ca.Function("f", [t, x, qe, z, p], [ca.solve(A, x, "lapacklu"), z, 0])
    with pytest.raises(ExportError, match="cannot be expanded to an SX Function .*LapackLu"):
        CExporter(solve, info)
    t, x, qe, z, p, free = (ca.SX.sym(n, k) for n, k in (("t", 1), ("x", 2), ("qe", 0), ("z", 1), ("p", 1), ("y", 1)))
    loose = ca.Function("f", [t, x, qe, z, p], [x + free, z, 0], {"allow_free": True})
    with pytest.raises(ExportError, match=r"free variables \['y'\]"):
        PythonExporter(loose, info)
