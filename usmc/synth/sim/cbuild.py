"""CasADi Functions generated as C, compiled once and cached on disk by content hash.

The cache key is the SHA-256 of the Functions (their CasADi serialisation, which fixes the
generated C source; or, with :func:`compiled_by_key`, of the parts they are assembled from),
the compiler command and the CasADi version, so the same Function on
another process or machine (a Dask worker) finds the shared library already built or builds it
once; a changed design changes the Functions and the key.

Cache folder: ``$USMC_CACHE_DIR``, else ``$XDG_CACHE_HOME/usmc``, else ``~/.cache/usmc``
(``compiled/<key>.so``).  A library is compiled to a temporary name and renamed into place, so
concurrent builders never load a half-written file.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Callable, Sequence

import casadi as ca

from usmc import progress

CFLAGS = ("-shared", "-fPIC")
#: Optimisation of a library unless its caller chooses (the fixed-step loops run in C alone).
OPTIMISE = "-O2"
#: Compiler invocations made by this process (a cache hit makes none).
COMPILER_CALLS = {"count": 0}
_LOADED: dict[str, ca.Function] = {}


class CompileError(RuntimeError):
    """No C compiler, or the generated code did not compile (an environment fault, not bad input)."""


def cache_dir() -> Path:
    """The folder of compiled libraries (see module docstring)."""
    from usmc.cache import cache_folder

    return cache_folder("compiled")


def compiler() -> str:
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise CompileError(f"C compiler: {cc!r} not found (expected gcc on PATH, or CC set)")
    return cc


def generate(functions: list[ca.Function], name: str) -> str:
    """C source of ``functions`` (CasADi codegen, no main, no header)."""
    cg = ca.CodeGenerator(name + ".c", {"with_header": False, "casadi_real": "double"})
    for fn in functions:
        cg.add(fn)
    return cg.dump()


def compiled(functions: list[ca.Function], name: str = "usmc_sim") -> dict[str, ca.Function]:
    """The ``functions`` as compiled external Functions, by name (built or taken from the cache)."""
    parts = [fn.serialize() for fn in functions]
    return compiled_by_key(parts, lambda: functions, [fn.name() for fn in functions], name)


def compiled_by_key(
    key_parts: Sequence[str | bytes],
    make: Callable[[], list[ca.Function]],
    names: Sequence[str],
    name: str = "usmc_sim",
    optimise: str = OPTIMISE,
    what: str = "",
) -> dict[str, ca.Function]:
    """Compiled Functions ``names`` of a library keyed by ``key_parts``; ``make`` builds them on a miss.

    ``optimise`` is gcc's optimisation flag (part of the key); ``what`` names what the library
    is for in the stage line (each loop of a run is its own library: one line per loop compiled).

    ``key_parts`` must fix the generated C: the serialisations of the Functions, or of the
    Functions they are assembled from together with everything else the assembly depends on
    (so that a cache hit need not assemble them at all).
    """
    cc = compiler()
    flags = (optimise, *CFLAGS)
    digest = hashlib.sha256("\0".join([name, cc, *flags, getattr(ca, "__version__", "")]).encode())
    for part in key_parts:
        digest.update(part.encode() if isinstance(part, str) else part)
    key = digest.hexdigest()[:32]
    folder = cache_dir()
    lib = folder / f"{key}.so"
    if not lib.exists():
        progress.stage(f"compiling {what or 'the simulation loop'} in C ({name}; kept in the user cache)")
        functions = make()
        if sorted(fn.name() for fn in functions) != sorted(names):
            raise ValueError(f"{name}: built {[fn.name() for fn in functions]}, expected {list(names)}")
        source = generate(functions, name)
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            src = Path(tmp) / f"{name}.c"
            src.write_text(source)
            out = Path(tmp) / f"{key}.so"
            COMPILER_CALLS["count"] += 1
            proc = subprocess.run([cc, *flags, "-o", str(out), str(src), "-lm"], capture_output=True, text=True)
            if proc.returncode != 0:
                raise CompileError(f"{name}.c: compilation failed ({proc.stderr.strip().splitlines()[-1:]})")
            from usmc import cache

            if cache.store("compiled", lib.name, out.read_bytes()) is None:
                raise CompileError(f"{lib}: cannot write the compiled library in the cache folder")
    return {fname: _load(fname, lib) for fname in names}


def _load(fname: str, lib: Path) -> ca.Function:
    key = f"{lib}:{fname}"
    if key not in _LOADED:
        _LOADED[key] = ca.external(fname, str(lib))
    return _LOADED[key]
