"""The exported usmc_update (update.h, update.c, update.py): C, Python and the CasADi Function agree
to 1e-12 over 1,000 seeded inputs, also under ASan/UBSan, and the status contract holds."""

from __future__ import annotations

import ctypes
import importlib.util
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from usmc.synth.design.loader import load_design
from usmc.synth.estimate.loop import build_update
from usmc.synth.export.update import render_update
from usmc.synth.pipeline import synthesize

ROOT = Path(__file__).resolve().parent.parent
DESIGN = ROOT / "examples" / "designs" / "segbot-hw-figure8-sensors.toml"
DT = 0.01
RTOL = 1e-12
N_RANDOM = 1000
CC = shutil.which("cc")
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-Wpedantic", "-O2"]
SANITIZE = ["-std=c99", "-O0", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined"]
SANITIZER_ENV = {"ASAN_OPTIONS": "detect_leaks=0:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"}
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc)")

DRIVER = r"""
#include <stdio.h>
#include "update.h"
/* One line per point: t, sensors, s, p; prints status, duty, s_out, estimate. */
int main(void)
{
    double t, sensors[USMC_UPD_NSENS], s[USMC_UPD_NS], p[USMC_UPD_NP];
    double duty[USMC_UPD_NU], s_out[USMC_UPD_NS], est[USMC_UPD_NEST];
    int i, status;
    while (scanf("%lf", &t) == 1) {
        for (i = 0; i < USMC_UPD_NSENS; ++i) if (scanf("%lf", &sensors[i]) != 1) return 2;
        for (i = 0; i < USMC_UPD_NS; ++i) if (scanf("%lf", &s[i]) != 1) return 2;
        for (i = 0; i < USMC_UPD_NP; ++i) if (scanf("%lf", &p[i]) != 1) return 2;
        status = usmc_update(t, sensors, s, p, duty, s_out, est);
        printf("%d", status);
        for (i = 0; i < USMC_UPD_NU; ++i) printf(" %.17g", duty[i]);
        for (i = 0; i < USMC_UPD_NS; ++i) printf(" %.17g", s_out[i]);
        for (i = 0; i < USMC_UPD_NEST; ++i) printf(" %.17g", est[i]);
        printf("\n");
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    syn = synthesize(load_design(str(DESIGN)))
    upd = build_update(syn, DT)
    folder = tmp_path_factory.mktemp("update")
    for name, text in render_update(syn, DT).items():
        (folder / name).write_text(text)
    spec = importlib.util.spec_from_file_location("usmc_update_export", folder / "update.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return syn, upd, folder, module


def points(syn, upd, count: int, seed: int) -> list[tuple]:
    """Seeded inputs around a running loop: counts, gyro, accelerometer, s near s0, p near the defaults."""
    rng = np.random.default_rng(seed)
    lay = upd.layout
    out = []
    for _ in range(count):
        t = rng.uniform(0.0, 60.0)
        counts = np.floor(rng.uniform(-20000, 20000, 2))
        gyro = rng.normal(0.0, 0.5)
        accel = np.array([rng.normal(0.0, 1.0), 9.81 + rng.normal(0.0, 1.0)])
        s = lay.s0 + rng.normal(0.0, 0.05, len(lay.s0)) * np.maximum(1.0, np.abs(lay.s0))
        p = np.asarray(syn.p) * (1.0 + rng.uniform(-0.05, 0.05, len(syn.p)))
        out.append((t, np.r_[counts, gyro, accel], s, p))
    return out


def casadi_out(upd, pt):
    t, sens, s, p = pt
    r = upd.function(t=t, sensors=sens, s=s, p=p)
    return int(r["status"]), *(np.array(r[k]).ravel() for k in ("duty", "s_next", "estimate"))


def assert_close(a, b, what: str) -> None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    err = np.abs(a - b) / np.maximum(1.0, np.abs(b))
    assert a.shape == b.shape and np.all(err <= RTOL), f"{what}: max relative error {np.max(err):.3g}"


class CUpdate:
    def __init__(self, path: Path, upd):
        self.fn = ctypes.CDLL(str(path)).usmc_update
        self.fn.restype = ctypes.c_int
        self.fn.argtypes = [ctypes.c_double] + [ctypes.POINTER(ctypes.c_double)] * 6
        lay = upd.layout
        self.sizes = len(lay.duty), len(lay.state), len(lay.estimate)

    def __call__(self, t, sens, s, p):
        ptr = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
        ins = [np.ascontiguousarray(v, dtype=float) for v in (sens, s, p)]
        duty, s_out, est = (np.zeros(k) for k in self.sizes)
        status = self.fn(float(t), *map(ptr, ins), ptr(duty), ptr(s_out), ptr(est))
        return status, duty, s_out, est


@pytest.fixture(scope="module")
def c_update(export):
    if CC is None:
        pytest.skip("no C compiler (cc)")
    syn, upd, folder, _ = export
    for cmd in (
        [CC, *STRICT, "-fPIC", "-c", "update.c", "-o", "update.o"],
        [CC, "-shared", "update.o", "-lm", "-o", "libupdate.so"],
    ):
        run = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
    return CUpdate(folder / "libupdate.so", upd)


def test_header_documents_sensors_and_units(export):
    _, upd, folder, module = export
    header = (folder / "update.h").read_text()
    for ch in upd.layout.sensors:
        assert f"{ch.name} [{ch.unit}]" in header
    assert "int usmc_update(" in header and "USMC_UPD_S0" in header
    assert module.SENSOR_NAMES == ("enc:psi_r", "enc:psi_l", "gyro:theta", "accel:x", "accel:z")
    assert np.allclose(module.S0, upd.layout.s0, rtol=0, atol=0)


def test_python_matches_casadi(export):
    syn, upd, _, module = export
    for k, pt in enumerate(points(syn, upd, N_RANDOM, seed=11)):
        want = casadi_out(upd, pt)
        duty, s_next, status, est = module.usmc_update(*pt)
        assert status == want[0], f"point {k}: status"
        for name, a, b in (("duty", duty, want[1]), ("s_next", s_next, want[2]), ("estimate", est, want[3])):
            assert_close(a, b, f"point {k}: {name}")


@needs_cc
def test_c_matches_casadi_and_python(export, c_update):
    syn, upd, _, module = export
    statuses = set()
    for k, pt in enumerate(points(syn, upd, N_RANDOM, seed=11)):
        want = casadi_out(upd, pt)
        got = c_update(*pt)
        py = module.usmc_update(*pt)
        statuses.add(got[0])
        assert got[0] == want[0] == py[2], f"point {k}: status"
        for i, name in enumerate(("duty", "s_next", "estimate")):
            assert_close(got[1 + i], want[1 + i], f"point {k}: C {name}")
        assert_close(got[1], py[0], f"point {k}: C vs Python duty")
    assert 0 in statuses


@needs_cc
def test_c_sanitizers_clean_and_non_finite_status(export):
    """-fsanitize=address,undefined on 100 points plus nan/inf sensors: no report, same results;
    a non-finite sensor gives status 2, duty 0 and s_out = s_in."""
    syn, upd, folder, _ = export
    (folder / "driver.c").write_text(DRIVER)
    build = subprocess.run(
        [CC, *SANITIZE, "driver.c", "update.c", "-lm", "-o", "driver_san"], cwd=folder, capture_output=True, text=True
    )
    assert build.returncode == 0, build.stderr
    pts = points(syn, upd, 100, seed=5)
    bad = []
    for j, v in enumerate((np.nan, np.inf, -np.inf)):
        t, sens, s, p = pts[j]
        sens = sens.copy()
        sens[j + 2] = v
        bad.append((t, sens, s, p))
    allp = pts + bad
    text = "\n".join(" ".join(repr(float(v)) for v in np.r_[t, sens, s, p]) for t, sens, s, p in allp)
    run = subprocess.run(
        [str(folder / "driver_san")],
        input=text + "\n",
        capture_output=True,
        text=True,
        env={**os.environ, **SANITIZER_ENV},
        timeout=120,
    )
    assert run.returncode == 0 and "runtime error" not in run.stderr and "Sanitizer" not in run.stderr, run.stderr
    rows = [[float(v) for v in line.split()] for line in run.stdout.splitlines()]
    assert len(rows) == len(allp)
    nu, ns = len(upd.layout.duty), len(upd.layout.state)
    for k, (pt, row) in enumerate(zip(allp, rows)):
        want = casadi_out(upd, pt)
        assert int(row[0]) == want[0], f"point {k}: status"
        assert_close(row[1 : 1 + nu], want[1], f"point {k}: duty")
        assert_close(row[1 + nu : 1 + nu + ns], want[2], f"point {k}: s_out")
    for pt, row in zip(bad, rows[len(pts) :]):
        assert int(row[0]) == 2
        assert np.all(np.array(row[1 : 1 + nu]) == 0.0)
        assert np.array_equal(row[1 + nu : 1 + nu + ns], pt[2])


def test_render_all_adds_update_only_with_estimation(export):
    from usmc.synth.export import render_all

    syn = export[0]
    assert {"update.h", "update.c", "update.py"} <= set(render_all(syn, DT))
    plain = synthesize(load_design("segbot-hw"))
    assert not {"update.h", "update.c", "update.py"} & set(render_all(plain, DT))
