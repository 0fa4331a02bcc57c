"""Commands about designs: designs, synthesize."""

from __future__ import annotations

from typing import Optional

import typer

from usmc.commands.common import (
    DESIGN_HELP,
    JSON_HELP,
    _emit_json,
    _progress,
    _user_errors,
    app,
)
from usmc.commands.human import PARAM_HELP_DESIGN, with_parameters

#: Every file ``synthesize`` may write into --out.
EXPORT_NAMES = (
    "gains.json", "controller.c", "controller.h", "controller_main.c", "controller.py",
    "update.c", "update.h", "update.py", "report.pdf", "dynamics.json",
)  # fmt: skip


@app.command("designs")
@_user_errors
def designs_cmd(json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    """List the built-in designs (the thesis's experiments).

    Example: usmc designs
    """
    from usmc.synth.design.loader import builtin_designs, load_design

    rows = []
    for name in builtin_designs():
        d = load_design(name)
        rows.append(
            {
                "name": name,
                "model": d.model.name,
                "tracked": ", ".join(d.tracked),
                "free": ", ".join(d.free),
                "gains": "matched" if d.match else "explicit",
                "reference": d.thesis,
            }
        )
    if json_out:
        _emit_json(rows)
        return
    from usmc.commands.human import show, table

    t = table("built-in designs", "name", "model", "tracked", "free", "gains", "thesis", wrap=["thesis"], leading=1)
    for r in rows:
        t.add_row(r["name"], r["model"], r["tracked"], r["free"], r["gains"], r["reference"])
    show(t)


@app.command("synthesize")
@_user_errors
def synthesize_cmd(
    design: str = typer.Argument(..., help=DESIGN_HELP),
    out: str = typer.Option(..., "--out", help="Output folder (written atomically): gains.json, controller.c/.h/.py."),
    dt: Optional[float] = typer.Option(
        None,
        "--dt",
        help="Sample time [s] to judge and export the loop at (default: 1 / the design's rate, else 0.01 s).",
    ),
    with_report: bool = typer.Option(False, "--report", help="Also write DIR/report.pdf."),
    json_out: bool = typer.Option(False, "--json", help=JSON_HELP),
    match_rate: float = typer.Option(
        None, "--rate", help="Match the gains to the discrete LQR at this rate [Hz] (as [match] rate = HZ)."
    ),
    rate_scan: bool = typer.Option(
        False, "--rate-scan", help="Also find the slowest stable sample rate [Hz] (sampled.min_stable_rate)."
    ),
    param: Optional[str] = typer.Option(None, "--param", help=PARAM_HELP_DESIGN),
    precision: Optional[str] = typer.Option(
        None, "--precision", help="C type of the export: double or single (default: [export] precision, else double)."
    ),
):
    """Build the USMC law, take or match its gains (LQR + IPOPT), judge its stability, export it.

    Writes DIR/gains.json, DIR/controller.c, DIR/controller.h, DIR/controller_main.c (a loop at
    the rate) and DIR/controller.py.  One rate: the closed loop is judged continuous and sampled
    (ZOH) at the rate the export runs at, 1/dt when --dt is given, else the design's [simulation]
    or [match] rate, else 100 Hz.  Writes nothing and exits with code 3 when a match is inexact
    (unless accept_best_fit = true), 4 when the law is singular at the operating point or a loop
    is unstable at that rate (unless accept_unstable = true in [control]).

    Example: usmc synthesize segbot-matched --dt 0.002 --out build/segbot
    """
    from usmc.commands.common import _number
    from usmc.synth.design.loader import load_design
    from usmc.synth.pipeline import controller_rate, synthesize
    from usmc.writing import check_folder

    check_folder(out, EXPORT_NAMES, label="--out")  # before the synthesis, not after it printed
    dt = _number(dt, "--dt", low=1e-6, high=10.0)
    if precision is not None and precision not in ("double", "single"):
        from usmc.errors import InputError

        raise InputError(f"--precision: is {precision!r} (expected double or single)")
    d = with_parameters(load_design(design), param)
    if precision is not None:
        from dataclasses import replace

        d = replace(d, export={"precision": precision})
    if match_rate is not None:
        match_rate = float(_number(match_rate, "--rate", low=0.0, low_open=True) or match_rate)
        if d.match is None:
            from usmc.errors import DesignError

            raise DesignError(f"--rate: design {d.name!r} has explicit gains (expected a [match] table)")
        from dataclasses import replace

        d = replace(d, match=replace(d.match, rate=float(match_rate)), simulation=replace(d.simulation, rate=None))
    rate = controller_rate(d, dt)
    if d.rate is not None and abs(rate - d.rate) > 1e-12 * d.rate:
        typer.echo(
            f"usmc: note: --dt {dt:g} s runs the controller at {rate:g} Hz, not at the design's {d.rate:g} Hz: "
            f"the loop is judged and exported at {rate:g} Hz",
            err=True,
        )
    with _progress(f"synthesising {d.name}" + (" (matching gains)" if d.match else "")):
        result = synthesize(d, rate=rate)
    data = result.gains_json()
    data["export"] = {
        "precision": str(d.export.precision),
        "actuator": str(d.actuator.type) if d.actuator is not None else "torque",
    }
    if rate_scan:
        from usmc.synth.ratescan import rate_scan as scan_rates

        with _progress(f"scanning the sample rate of {d.name}"):
            scan = scan_rates(result)
        data["sampled"] = {**(data.get("sampled") or {}), "min_stable_rate": scan.min_stable_rate}
        data["rate_scan"] = scan.to_dict()
    for warning in result.warnings:
        typer.echo(f"usmc: warning: {warning}", err=True)
    code = _verdict_messages(d, result, data)
    if json_out:
        _emit_json(data)
    else:
        _print_synthesis(d, data, result)
        if rate_scan:
            f_min = data["sampled"]["min_stable_rate"]
            shown = "none in the scanned range" if f_min is None else f"{f_min:.5g} Hz"
            typer.echo(f"slowest stable sample rate: {shown} ({scan.reason})")
    if code:
        raise typer.Exit(code)
    files = _render(d, result, data, with_report)
    from usmc.writing import write_folder

    write_folder(out, files, label="--out")
    if not json_out:
        typer.echo(f"wrote {', '.join(f'{out}/{name}' for name in files)}")


def _verdict_messages(d, result, data) -> int:
    """Print the stability and match verdicts on stderr; the exit code they call for (0, 3, 4)."""
    from usmc.synth.gains.stability import Verdict

    accept = bool(getattr(d, "accept_unstable", False))
    code = 0
    for loop in (result.continuous, result.sampled):
        if loop is None or loop.verdict is Verdict.STABLE:
            continue
        if loop.verdict is Verdict.UNSTABLE and not accept:
            typer.echo(
                f"usmc: error: {loop.describe()} (set accept_unstable = true in [control] to write it anyway)", err=True
            )
            code = 4
        else:
            note = " (accept_unstable = true: written anyway)" if loop.verdict is Verdict.UNSTABLE else ""
            typer.echo(f"usmc: warning: {loop.describe()}{note}", err=True)
    if data["exact"] is False and not d.match.accept_best_fit:
        typer.echo(
            "usmc: error: the gain match is not exact; set accept_best_fit = true in [match] to accept it", err=True
        )
        code = 3  # the inexact match comes first: the gains are not the design's
    if code:
        typer.echo("usmc: nothing written", err=True)
    return code


def _render(d, result, data, with_report) -> dict:
    from usmc.jsonio import dumps
    from usmc.synth.export import render_all

    files: dict = {"gains.json": dumps(data) + "\n", **render_all(result)}
    if with_report:
        from usmc.synth.run import run

        with _progress(f"simulating {d.name} for the report"):
            the_run = run(d, synthesis=result)  # the synthesis above: no second match
        with _progress(f"writing the report of {d.name}"):
            from usmc.reports.pdf import report_files  # the plotting library's import counts to this stage

            files.update(report_files(the_run))
    return files


def _print_synthesis(d, data, result) -> None:
    """The design, Lambda, Kd, the linearised and LQR gains, the match and the loops' stability as tables."""
    from usmc.commands.human import (
        Dims,
        dims,
        entry_units,
        generalised_force,
        key_value_table,
        matrix_table,
        number,
        per,
        show,
        values_table,
    )
    from usmc.models.units import units_of

    units = units_of(d.model)
    q_names = list(d.model.coordinates)
    q = [dims(units.get(n)) for n in q_names]
    levels = ", ".join(f"{k} at {v} level" for k, v in data["underactuation"]["levels"].items())
    facts = [
        ("model", data["model"]),
        ("tracked", ", ".join(data["tracked"])),
        ("free", f"{', '.join(data['free'])} ({levels}; reference {data['free_reference']})"),
        ("solved", "; ".join(data["underactuation"]["rows"])),
    ]
    parts: list = [key_value_table(f"design {d.name}", facts)]
    if len(data["Lambda"]) == len(q_names):
        lam = dict(zip(q_names, data["Lambda"]))
        parts.append(values_table("Lambda: sliding surface", lam, dict.fromkeys(q_names, "1/s"), 6, "coordinate"))
    kd_units = entry_units([generalised_force(x) for x in q], q, Dims(s=1))
    parts.append(matrix_table("Kd: sliding gain", data["Kd"], q_names, q_names, kd_units))
    eig = data["sym_Kd_eigenvalues"]
    sign = "all positive" if min(eig) > 0 else "NOT all positive"
    parts.append(f"eigenvalues of sym(Kd): {', '.join(number(v, 6) for v in eig)} ({sign})")
    state = list(data["state"])
    inputs = list(d.model.inputs)
    for key, title in (("K_linearized", "K_linearized: the law linearised, u = -K x"), ("K_lqr", "K_lqr: LQR target")):
        K = data.get(key)
        if K is None:
            continue
        cols = state if len(K[0]) == len(state) else [f"x{j + 1}" for j in range(len(K[0]))]
        gain_units = [[per(units.get(u, ""), units.get(c, "")) for c in cols] for u in inputs]
        rows = inputs if len(K) == len(inputs) else [f"u{i + 1}" for i in range(len(K))]
        parts.append(matrix_table(title, K, rows, cols, gain_units if rows == inputs else None))
    if data["K_lqr"] is not None:
        verdict = "exact" if data["exact"] else "NOT exact (best fit)"
        match = [("residual", number(data["residual"])), ("on", ", ".join(data["columns"])), ("match", verdict)]
        sel = data.get("match")
        if sel:
            match += [
                ("solution family", f"dimension {sel['family_dimension']} (Jacobian rank {sel['rank']})"),
                (
                    "chosen",
                    f"{sel['criterion'].replace('_', ' ')} ({sel['start']}), "
                    f"distance {number(sel['distance_to_start'])}",
                ),
                ("found by", sel["route"]),
            ]
        parts.append(key_value_table("gain match", match))
    parts.extend(_loops_table(data))
    show(*parts)


def _loops_table(data: dict) -> list:
    """The continuous and sampled loops: verdict, spectral radius, worst mode, then its eigenvector."""
    from usmc.commands.human import complex_number, number, table

    t = table(
        "closed-loop stability (linearised at the operating point)",
        *("loop", "verdict", "spectral radius", "worst mode", "frequency", "damping", "outer loop"),
        right=("spectral radius", "frequency", "damping"),
        wrap=("outer loop",),
    )
    vectors: dict = {}
    for key in ("closed_loop", "sampled"):
        loop = data.get(key)
        if not loop:
            continue
        name = "continuous" if key == "closed_loop" else f"sampled at {number(loop['rate'])} Hz"
        mode = loop.get("worst_mode") or {}
        vectors[name] = mode.get("eigenvector") or {}
        t.add_row(
            name,
            loop["verdict"],
            number(loop.get("spectral_radius"), 6),
            complex_number(mode["eigenvalue"]) if mode else "-",
            "-" if mode.get("frequency") is None else f"{number(mode['frequency'])} rad/s",
            number(mode.get("damping"), 3),
            ", ".join(loop.get("passive_states") or []) or "-",
        )
    names = list(dict.fromkeys(n for v in vectors.values() for n in v))
    e = table("eigenvector of the worst mode (largest entry 1; entries under 5 % left out)", "state", *vectors)
    for n in names:
        e.add_row(n, *(complex_number(v[n], 3) if n in v else "" for v in vectors.values()))
    return [t, e] if names else [t]
