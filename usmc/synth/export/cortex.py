"""The Cortex-M4F build of an exported controller, and its run in QEMU (docs/export.md).

:func:`build_cortex_m4f` compiles ``controller.c`` with ``arm-none-eabi-gcc -mcpu=cortex-m4
-mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -O2`` (plus :data:`COMMON_FLAGS`), links it against
newlib's libm into a bare-metal image whose only caller is a use of ``usmc_step``, and reports:
text/data/bss of the object (``arm-none-eabi-size``); the worst-case stack of ``usmc_step`` (the
sum of ``-fstack-usage`` frames along the deepest path of GCC's call graph, ``-fcallgraph-info``;
every frame is static, no recursion); the double-precision helpers (``__aeabi_d*``) and heap
calls (``malloc`` ...) the image links.

:func:`run_parity` builds :file:`firmware/parity_main.c` for the host and for QEMU's
``mps2-an386`` (a Cortex-M4F with an FPU), runs both on the same states, and returns their
outputs as float bits, with the target's instructions per step: QEMU runs with ``-icount
shift=0`` (the virtual clock advances by one instruction), SysTick counts that clock, and a
loop of a known number of instructions calibrates instructions per tick.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from usmc.errors import ExportError
from usmc.synth.export.precision import c_float

#: The target's code generation flags.
TARGET_FLAGS = ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-O2")
#: Flags of every build of the exported C: C99, warnings as errors on any promotion to double,
#: no contraction of a * b + c into a fused multiply-add (the host has none: same IEEE operations).
COMMON_FLAGS = (
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Wdouble-promotion",
    "-Wfloat-conversion",
    "-Werror",
    "-ffp-contract=off",
    "-fno-math-errno",
)
#: Symbols of the heap.
HEAP = ("malloc", "free", "calloc", "realloc", "_malloc_r", "_free_r", "_sbrk", "_sbrk_r")
TOOLS = ("arm-none-eabi-gcc", "arm-none-eabi-size", "arm-none-eabi-nm")
INSTALL = "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm"
QEMU = "qemu-system-arm"


@dataclass(frozen=True)
class TargetBuild:
    """What :func:`build_cortex_m4f` reports.

    Attributes
    ----------
    text, data, bss : int
        Bytes of ``controller.o`` (``arm-none-eabi-size``).
    stack : int
        Worst-case stack of one ``usmc_step`` call, in bytes.
    stack_path : tuple of str
        The functions along that path.
    double_helpers, heap_calls : tuple of str
        ``__aeabi_d*`` and heap symbols linked into the image (empty when clean).
    libm : tuple of str
        The C library functions ``controller.o`` calls (``sinf`` ...).
    flags : tuple of str
    """

    text: int
    data: int
    bss: int
    stack: int
    stack_path: tuple[str, ...]
    double_helpers: tuple[str, ...]
    heap_calls: tuple[str, ...]
    libm: tuple[str, ...]
    flags: tuple[str, ...]

    def to_dict(self) -> dict:
        return {
            "target": "cortex-m4f",
            "flags": list(self.flags),
            "text": self.text,
            "data": self.data,
            "bss": self.bss,
            "stack": self.stack,
            "stack_path": list(self.stack_path),
            "double_helpers": list(self.double_helpers),
            "heap_calls": list(self.heap_calls),
            "libm": list(self.libm),
        }


def missing_tools(qemu: bool = False) -> list[str]:
    """The cross tools (and QEMU) not on the PATH."""
    return [t for t in (*TOOLS, *((QEMU,) if qemu else ())) if shutil.which(t) is None]


def _require(qemu: bool = False) -> None:
    missing = missing_tools(qemu)
    if missing:
        raise ExportError(f"{', '.join(missing)} not found (expected the Debian packages: {INSTALL})")


def _run(cmd: list[str], cwd: Path, what: str, timeout: float = 300.0, stderr: bool = False) -> str:
    """Run ``cmd``; its stdout (or stderr, where QEMU writes the semihosting console)."""
    try:
        done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        raise ExportError(f"{what}: {cmd[0]} did not finish in {timeout:g} s") from None
    if done.returncode != 0:
        first = (done.stderr.strip() or done.stdout.strip()).splitlines()
        raise ExportError(f"{what}: {cmd[0]} failed ({first[0] if first else 'exit ' + str(done.returncode)})")
    return done.stderr if stderr else done.stdout


def _firmware(name: str) -> str:
    return (resources.files("usmc.synth.export") / "firmware" / name).read_text()


def _require_single(folder: Path) -> None:
    header = folder / "controller.h"
    if not header.is_file():
        raise ExportError(f"{folder}: no controller.h (expected the folder of usmc synthesize --out)")
    if "#define USMC_SINGLE_PRECISION 1" not in header.read_text():
        raise ExportError(
            f"{header}: a double-precision export (expected a single-precision one for a single-precision FPU)"
        )


_USE = """\
#include "controller.h"
volatile float usmc_sink;
int main(void)
{
    static float x[USMC_DIM(USMC_NX)], qe[USMC_DIM(USMC_NQE)], z[USMC_DIM(USMC_NZ)], u[USMC_DIM(USMC_NU)];
    static const float p[USMC_DIM(USMC_NP)] = USMC_P_DEFAULT;
    int status = usmc_step(usmc_sink, x, qe, z, p, u, z);
    usmc_sink = u[0] + (float) status;
    return 0;
}
"""


def build_cortex_m4f(folder: str | Path, out: str | Path | None = None) -> TargetBuild:
    """Compile and link the single-precision export in ``folder`` for the Cortex-M4F (module docstring).

    ``out`` keeps the objects and the image (a temporary folder otherwise).
    """
    folder = Path(folder)
    _require_single(folder)
    _require()
    with tempfile.TemporaryDirectory(prefix="usmc-m4f-") as tmp:
        work = Path(out) if out is not None else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for name in ("controller.c", "controller.h"):
            shutil.copyfile(folder / name, work / name)
        (work / "use.c").write_text(_USE)
        (work / "mps2_start.c").write_text(_firmware("mps2_start.c"))
        (work / "mps2.ld").write_text(_firmware("mps2.ld"))
        gcc = ["arm-none-eabi-gcc", *TARGET_FLAGS, *COMMON_FLAGS]
        what = f"{folder}: the Cortex-M4F build"
        _run([*gcc, "-fstack-usage", "-fcallgraph-info=su", "-c", "controller.c", "-o", "controller.o"], work, what)
        _run([*gcc, "-c", "use.c", "-o", "use.o"], work, what)
        _run([*gcc, "-c", "mps2_start.c", "-o", "mps2_start.o"], work, what)
        _run(
            # nosys: stubs of the system calls, so that a heap call links and is reported
            [*gcc, "-nostartfiles", "--specs=nosys.specs", "-T", "mps2.ld", "-Wl,--gc-sections", "-o", "controller.elf"]
            + ["use.o", "controller.o", "mps2_start.o", "-lm", "-lc", "-lgcc"],
            work,
            what,
        )
        sizes = _run(["arm-none-eabi-size", "controller.o"], work, what).splitlines()[-1].split()
        linked = _symbols(_run(["arm-none-eabi-nm", "controller.elf"], work, what))
        undefined = _symbols(_run(["arm-none-eabi-nm", "-u", "controller.o"], work, what))
        stack, path = worst_stack((work / "controller.ci").read_text(), "usmc_step")
        return TargetBuild(
            text=int(sizes[0]),
            data=int(sizes[1]),
            bss=int(sizes[2]),
            stack=stack,
            stack_path=path,
            double_helpers=tuple(s for s in linked if s.startswith("__aeabi_d")),
            heap_calls=tuple(s for s in linked if s in HEAP),
            libm=tuple(s for s in undefined if not s.startswith("__")),
            flags=(*TARGET_FLAGS, *COMMON_FLAGS),
        )


def _symbols(nm: str) -> tuple[str, ...]:
    return tuple(sorted({line.split()[-1] for line in nm.splitlines() if line.strip()}))


def worst_stack(ci: str, root: str) -> tuple[int, tuple[str, ...]]:
    """The deepest static stack from ``root`` in a ``-fcallgraph-info=su`` graph (VCG text).

    Callees without a frame in the graph (library calls such as ``sinf``) count as 0 here; the
    report names them (``libm``).
    """
    frames: dict[str, int] = {}
    for title, label in re.findall(r'node:\s*\{\s*title:\s*"([^"]+)"\s*label:\s*"([^"]*)"', ci):
        found = re.search(r"(\d+) bytes \((\w+)", label)
        frames[title] = int(found.group(1)) if found else 0
        if found and found.group(2) != "static":
            raise ExportError(f"{title}: its stack frame is {found.group(2)} (expected static)")
    edges: dict[str, list[str]] = {}
    for a, b in re.findall(r'edge:\s*\{\s*sourcename:\s*"([^"]+)"\s*targetname:\s*"([^"]+)"', ci):
        edges.setdefault(a, []).append(b)
    names = {t.split(":")[-1]: t for t in frames}
    start = names.get(root)
    if start is None:
        raise ExportError(f"the call graph has no {root}")

    def deepest(node: str, seen: tuple[str, ...]) -> tuple[int, tuple[str, ...]]:
        if node in seen:
            raise ExportError(f"{node.split(':')[-1]}: recursive (expected a bounded stack)")
        best: tuple[int, tuple[str, ...]] = (0, ())
        for nxt in edges.get(node, []):
            best = max(best, deepest(nxt, (*seen, node)))
        return frames.get(node, 0) + best[0], (node.split(":")[-1], *best[1])

    return deepest(start, ())


# --------------------------------------------------------------------------- parity runs


@dataclass(frozen=True)
class ParityRun:
    """Outputs of the host and target builds on the same states (:func:`run_parity`).

    ``host`` and ``target`` are (N, nu + nz + 1) arrays of float32 bits (u, z_out, status);
    ``instructions_per_step`` the target's mean over the states.
    """

    host: np.ndarray
    target: np.ndarray
    instructions_per_step: float
    instructions_per_tick: float

    def values(self, which: str) -> np.ndarray:
        """The float values of ``host`` or ``target`` (the status column as float bits too)."""
        return getattr(self, which).astype(np.uint32).view(np.float32).astype(float)


def parity_header(t, X, QE, Z, p) -> str:
    """``parity_states.h``: N states as float literals (PARITY_N, PARITY_T, PARITY_X ...)."""
    n = len(t)

    def rows(a, width):
        a = np.asarray(a, float).reshape(n, -1) if width else np.zeros((n, 1))
        return ",\n".join("    { " + ", ".join(c_float(v) for v in r) + " }" for r in a)

    nx, nqe, nz = np.shape(X)[1], np.shape(QE)[1] if np.size(QE) else 0, np.shape(Z)[1] if np.size(Z) else 0
    return (
        f"#define PARITY_N {n}\n"
        f"static const float PARITY_T[{n}] = {{ {', '.join(c_float(v) for v in t)} }};\n"
        f"static const float PARITY_X[{n}][{nx}] = {{\n{rows(X, nx)}\n}};\n"
        f"static const float PARITY_QE[{n}][{max(nqe, 1)}] = {{\n{rows(QE, nqe)}\n}};\n"
        f"static const float PARITY_Z[{n}][{max(nz, 1)}] = {{\n{rows(Z, nz)}\n}};\n"
        f"static const float PARITY_P[{max(len(p), 1)}] = {{ {', '.join(c_float(v) for v in p) or '0.0f'} }};\n"
    )


def _parse(text: str, width: int) -> np.ndarray:
    rows = [line.split() for line in text.splitlines() if line and not line.startswith(("ticks", "calibration"))]
    if any(len(r) != width for r in rows):
        raise ExportError(f"the parity program printed a line that is not {width} hex words")
    return np.array([[int(v, 16) for v in r] for r in rows], dtype=np.uint64)


def run_parity(
    folder: str | Path, t, X, QE, Z, p, timeout: float = 600.0, extra_sources: dict[str, str] | None = None
) -> ParityRun:
    """Run ``usmc_step`` of the single-precision export in ``folder`` on the host and in QEMU.

    ``extra_sources`` (file name -> C source) are compiled into both builds.
    """
    folder = Path(folder)
    _require_single(folder)
    _require(qemu=True)
    if shutil.which("cc") is None:
        raise ExportError("cc not found (expected a host C compiler)")
    header = (folder / "controller.h").read_text()
    nu = int(re.search(r"#define USMC_NU (\d+)", header).group(1))  # type: ignore[union-attr]
    nz = int(re.search(r"#define USMC_NZ (\d+)", header).group(1))  # type: ignore[union-attr]
    with tempfile.TemporaryDirectory(prefix="usmc-parity-") as tmp:
        work = Path(tmp)
        for name in ("controller.c", "controller.h"):
            shutil.copyfile(folder / name, work / name)
        for name in ("parity_main.c", "mps2_start.c", "mps2.ld"):
            (work / name).write_text(_firmware(name))
        (work / "parity_states.h").write_text(parity_header(t, X, QE, Z, p))
        extra = sorted(extra_sources or {})
        for name in extra:
            (work / name).write_text((extra_sources or {})[name])
        what = f"{folder}: the parity build"
        _run(["cc", "-O2", *COMMON_FLAGS, "controller.c", "parity_main.c", *extra, "-lm", "-o", "host"], work, what)
        host = _run([str(work / "host")], work, what)
        gcc = ["arm-none-eabi-gcc", *TARGET_FLAGS, *COMMON_FLAGS, "-DUSMC_TARGET", "-nostartfiles", "-T", "mps2.ld"]
        _run(
            [*gcc, "controller.c", "parity_main.c", "mps2_start.c", *extra, "-lm", "-lc", "-lgcc", "-o", "m4f.elf"],
            work,
            what,
        )
        qemu = [QEMU, "-M", "mps2-an386", "-nographic", "-monitor", "none", "-serial", "none"]
        qemu += ["-semihosting-config", "enable=on,target=native", "-icount", "shift=0", "-kernel", "m4f.elf"]
        target = _run(qemu, work, f"{folder}: the QEMU run", timeout, stderr=True)
    target = target.replace("\r", "")
    ticks = re.search(r"^ticks (\w+) (\w+) (\w+)$", target, re.M)
    cal = re.search(r"^calibration (\w+) (\w+)$", target, re.M)
    if ticks is None or cal is None:
        raise ExportError(f"{folder}: the QEMU run printed no tick counts")
    per_tick = int(cal.group(2), 16) / int(cal.group(1), 16)
    steps = int(ticks.group(3), 16)
    per_step = (int(ticks.group(1), 16) - int(ticks.group(2), 16)) * per_tick / steps
    width = nu + nz + 1
    return ParityRun(_parse(host, width), _parse(target, width), float(per_step), float(per_tick))
