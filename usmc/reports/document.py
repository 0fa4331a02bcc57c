"""Sections 1-4 of the report as Typst markup: model, verification, linearisation and
controllability, synthesis (:mod:`usmc.reports.simulation` writes section 5).

Symbolic matrices are set in math mode: a matrix whose entries are short as one ``mat(...)``,
any other entry by entry, each a displayed formula that Typst breaks between its terms
(thesis eq 7-9 and 37 for the law).
"""

from __future__ import annotations

from usmc.reports import figures
from usmc.reports.formatting import eigenvalues_text, number, scientific
from usmc.reports.markup import (
    bullets,
    entry,
    equation,
    esc,
    figure,
    heading,
    m,
    matrix_rows,
    note,
    panels,
    paragraph,
    pretty_unit,
    prose,
    sym,
    syms,
    table,
    unit,
)
from usmc.reports.render import FULL, HALF, Figures
from usmc.reports.summary import summary_lines

#: Characters of Typst math (:func:`_width`) above which a matrix is set entry by entry.
MATRIX_CHARS = 150


def _width(math: str) -> int:
    """A rough width of Typst math in characters (function names and quotes count little)."""
    for word in ("frac(", "sqrt(", "dot(", "dot.double(", "italic(", "cos", "sin", '"'):
        math = math.replace(word, "x" if word in ("cos", "sin") else "")
    return len(math.replace(" ", ""))


def matrix_math(title: str, mat, appendix: str) -> str:
    """A symbolic matrix: ``title = mat(...)`` when short, else its nonzero entries one by one."""
    rows = mat.entries
    entries = [e for row in rows for e in row]
    if not any(e.omitted for e in entries) and sum(_width(e.typst) for e in entries) <= MATRIX_CHARS:
        body = "; ".join(", ".join(e.typst for e in row) for row in rows)
        return f"$ {title} = mat({body}) $\n\n"
    n_rows, n_cols = mat.shape
    shown = [(i, j) for i in range(n_rows) for j in range(n_cols) if not (mat.symmetric and j < i)]
    nonzero = [(i, j) for i, j in shown if not rows[i][j].is_zero]
    parts = ["symmetric: the entries on and above the diagonal" if mat.symmetric else "entry by entry"]
    if len(nonzero) < len(shown):
        parts.append("the entries not listed are 0")
    if any(e.omitted for e in entries):
        parts.append(f"every term of the long ones is in {appendix}")
    out = [note(f"${title}$ " + esc(f"({n_rows} x {n_cols}), " + "; ".join(parts) + ":"))]
    for i, j in nonzero:
        idx = f"{i + 1}" if n_cols == 1 else f"{i + 1}{j + 1}"
        out.append(entry(f"{title}_({idx}) = {rows[i][j].typst}"))
    return "".join(out)


def _point_text(data) -> str:
    point = data.linear.operating_point
    if not point:
        return "at rest: every coordinate, rate and input 0"
    named = ", ".join(f"{sym(data, k)} = {esc(number(v))}" for k, v in point.items())
    return f"at {named} (other states and inputs 0)"


#: The choice of C the model's derivation made (:mod:`usmc.models.dynamics`), as the report states it.
C_CHOICE = {
    "christoffel": "C from the Christoffel symbols of the first kind, so that Ṁ - 2C is skew-symmetric.",
    "christoffel+skew": "C = C_Christoffel + S, S skew-symmetric and linear in the rates with S q̇ the "
    "residual Coriolis vector of the eliminated constraints; Ṁ - 2C is skew-symmetric.",
    "non-skew": "the residual Coriolis vector is not power-neutral: no skew-symmetric C exists; "
    "C reproduces the equations only.",
}


def _equations(eqs) -> list[str]:
    return [entry(f"{eq.lhs} = {eq.rhs.typst}") for eq in eqs]


def model_section(data) -> str:
    ref = f" Reference: {data.model_reference}." if data.model_reference else ""
    q, u = (", ".join(data.symbols.get(c, c) for c in names) for names in (data.coordinates, data.inputs))
    units = "; inputs: ".join(
        ", ".join(f"{sym(data, c)} in {esc(unit(data, c))}" for c in names) for names in (data.coordinates, data.inputs)
    )
    out = [
        heading(1, "Model", "sec-model"),
        prose(f"Model '{data.model}': {data.model_description}.{ref}"),
        equation(f"q = ({q}), quad u = ({u})"),
        note(f"Coordinates: {units}."),
    ]
    if data.definitions:
        out.append(paragraph("Holonomic substitutions (expanded everywhere; written back as their symbol below):"))
        out += _equations(data.definitions)
    if data.eliminated:
        text = "Eliminated by rolling constraints (reconstructed by integrating their rates)"
        out += [paragraph(f"{text}: {syms(data, data.eliminated)}."), *_equations(data.constraints)]
    has_ctrl = any(p.controller_value is not None for p in data.parameters)
    rows = [
        [esc(p.name), m(p.symbol), esc(number(p.value, 6)), esc(pretty_unit(p.unit) or "-")]
        + ([esc(number(p.controller_value, 6)) if p.controller_value is not None else "same"] if has_ctrl else [])
        for p in data.parameters
    ]
    header = ["name", "symbol", "value", "unit"] + (["controller believes"] if has_ctrl else [])
    cd = " + C_d dot(q)" if "Cd" in data.matrices else ""
    choice = C_CHOICE.get(data.c_choice, data.c_choice)
    out += [
        heading(2, "Parameters"),
        table(header, rows, align="lcrl" + ("r" if has_ctrl else "")),
        heading(2, "Equations of motion"),
        equation(f"M(q) dot.double(q) + C(q, dot(q)) dot(q) + G(q){cd} = B(q) u"),
        note(
            esc(
                f"Choice of C: {choice} Parameters are kept symbolic; entries are simplified with sympy "
                "(expand, trigsimp, factor, grouped by rates and trigonometric terms)."
            )
        ),
    ]
    appendix = data.appendix_name or "the dynamics.json appendix"
    for key, title in (("M", "M"), ("C", "C"), ("G", "G"), ("B", "B"), ("Cd", "C_d")):
        if key in data.matrices:
            out.append(matrix_math(title, data.matrices[key], appendix))
        if key == "C" and data.coriolis is not None:
            text = "The Coriolis and centrifugal vector $C dot(q)$, grouped by products of rates"
            out.append(note(f"{text} (the same for every admissible choice of C):"))
            out.append(matrix_math("(C dot(q))", data.coriolis, appendix))
    text = f"Every entry above, in plain sympy syntax, LaTeX and Typst, is in {appendix} next to this PDF."
    return "".join(out + [note(esc(text))])


def verification_section(data, figs: Figures) -> str:
    rows = [
        [esc(c.name), esc(scientific(c.value)), esc(scientific(c.tolerance)), "pass" if c.passed else "FAIL"]
        + [esc(c.detail)]
        for c in data.checks
    ]
    path = figs.add(figures.plot_checks, list(data.checks), size=(FULL, 0.35 * len(data.checks) + 1.0))
    return "".join(
        [
            heading(1, "Verification", "sec-verification"),
            prose(
                "Numerical checks of the derived dynamics at seeded random states (usmc.models.verify); each value "
                f"is compared with its tolerance. The command {data.verify_command} prints the same figures."
            ),
            table(
                ["check", "value", "tolerance", "result", "what is measured"],
                rows,
                align="lrrcl",
                widths=["auto", "auto", "auto", "auto", "1fr"],
                highlight=lambda i, j, c: ("good" if c == "pass" else "bad") if j == 3 else None,
            ),
            figure(
                path,
                "Value of each check (bar) against its tolerance (tick); mass_matrix_pd must exceed its tolerance, "
                "the others must not.",
            ),
            paragraph(f"#{'good' if data.all_checks_passed else 'bad'}[{summary_lines(data)[3]}]"),
        ]
    )


def _mode_text(mode: dict) -> str:
    """An uncontrollable mode (:mod:`usmc.models.controllability`): eigenvalue, multiplicity,
    left eigenvector by state name."""
    vector = ", ".join(
        f"{k}: {v if isinstance(v, list) else number(v)}" for k, v in mode.get("left_eigenvector", {}).items()
    )
    return (
        f"eigenvalue {mode.get('eigenvalue')} (multiplicity {mode.get('multiplicity', 1)}), left eigenvector {vector}"
    )


def linearisation_section(data) -> str:
    lin, aud = data.linear.linearisation, data.linear.audit
    kind = "an equilibrium"
    if lin.acceleration_residual >= 1e-9:
        kind = f"not an equilibrium (max {m('abs(dot.double(q))')} = {esc(scientific(lin.acceleration_residual))})"
    labels = [sym(data, s) for s in lin.state]
    modes = "; ".join(_mode_text(md) for md in lin.uncontrollable_modes) or "none"
    brackets = ", ".join(f"`{b}`" for b in aud.brackets)
    return "".join(
        [
            heading(1, "Linearisation and controllability", "sec-linearisation"),
            paragraph(f"$dot(x) = A (x - x^*) + B (u - u^*)$ {_point_text(data)}; the point is {kind}."),
            table(
                ["A"] + labels,
                matrix_rows(lin.A, labels),
                caption="$A = partial f / partial x$ (rows: state rates, columns: states)",
            ),
            table(
                ["B"] + [sym(data, u) for u in lin.inputs],
                matrix_rows(lin.B, labels),
                caption="$B = partial f / partial u$",
            ),
            prose(f"Open-loop eigenvalues of A: {eigenvalues_text(data.linear.linearisation.eigenvalues)} (1/s)."),
            heading(2, "Controllability"),
            bullets(
                [
                    esc(
                        f"Linear: controllable subspace of dimension {lin.controllability_rank} of {len(lin.state)} "
                        "(orthogonal staircase reduction)."
                    ),
                    esc(f"Uncontrollable modes (PBH): {modes}."),
                    esc(
                        f"Nonlinear: accessibility rank {aud.accessibility_rank} of {len(aud.state) or len(lin.state)}"
                        f" at the point with Lie brackets of depth up to {aud.depth}; generic rank nearby "
                        f"{aud.generic_rank}."
                    ),
                    esc("Spanning brackets (Philip Hall words; f the drift, g_i the input fields): ") + brackets + ".",
                ]
            ),
            paragraph(f"*Verdict:* {esc(aud.verdict)}."),
        ]
    )


#: The USMC law (thesis eq 7-9, 37) in Typst math.
LAW = (
    "dot(q)_r = dot(q)_d - Lambda (q - q_d), quad s = dot(q) - dot(q)_r, quad "
    "tau = M dot.double(q)_r + C dot(q)_r + G - K_d s, quad u = (B^T B)^(-1) B^T tau"
)


def _underactuation(data) -> list[str]:
    """The rows N^T tau = 0 solved for the free coordinates: the level of each, the denominator,
    the singular states."""
    und = data.gains.get("underactuation", {})
    out = [
        heading(2, "Underactuation solve"),
        paragraph(
            "$tau$ must lie in the range of $B$: with $N^T B = 0$ the rows $N^T tau = 0$ are solved for the free "
            "coordinates' desired motion."
        ),
        bullets([f"solved row: {esc(r)}" for r in und.get("rows", [])] or ["none (fully actuated)"]),
    ]
    integrated = " (desired position integrated as a controller state)"
    rows = [
        [sym(data, c), esc(f"{lvl} level" + (integrated if lvl == "velocity" else "")), esc(data.free_reference)]
        for c, lvl in und.get("levels", {}).items()
    ]
    if rows:
        out.append(table(["free coordinate", "solved at", "reference"], rows, align="cll"))
    if "denominator_min_relative" in und:
        ratio = number(und["denominator_min_relative"])
        out.append(prose(f"Denominator of the solve over 400 sampled states: min |den| / median |den| = {ratio}."))
    singular = und.get("singular_states", [])
    if singular:
        names = list(singular[0])
        out.append(
            table(
                ["singular state"] + [sym(data, k) for k in names],
                [[str(k + 1)] + [esc(number(s[c])) for c in names] for k, s in enumerate(singular)],
                caption="States where the solve's denominator vanishes (found by bisection between samples of "
                "opposite sign)",
            )
        )
    return out


def _unit_text(units) -> str:
    """The distinct units of a row or column of gains, joined by ``|``."""
    return esc(pretty_unit(" | ".join(dict.fromkeys(units))))


def _gain_tables(data) -> list[str]:
    """Lambda, Kd (with the units of its rows), the eigenvalues of sym(Kd), the target K and K
    linearised (with the units of their columns)."""
    g, coords = data.gains, [sym(data, c) for c in data.coordinates]
    kd_units, k_units = data.gain_units.get("Kd"), data.gain_units.get("K")
    kd_rows = matrix_rows(g["Kd"], [f"row {k + 1} ({c})" for k, c in enumerate(coords)])
    if kd_units and len(kd_units) == len(kd_rows):
        kd_rows = [r + [_unit_text(u)] for r, u in zip(kd_rows, kd_units)]
    eig = g.get("sym_Kd_eigenvalues", [])
    pd = "positive definite" if eig and min(eig) > 0 else "NOT positive definite"
    states, inputs = [sym(data, s) for s in g.get("state", [])], [sym(data, u) for u in data.inputs]

    def k_table(K, title: str, caption: str) -> str:
        header = [title] + states
        if k_units and len(k_units) == len(inputs) and len(k_units[0]) == len(states):
            header = [title] + [f"{s} #linebreak() #text(7pt)[{_unit_text(c)}]" for s, c in zip(states, zip(*k_units))]
        return table(header, matrix_rows(K, inputs), caption=caption)

    out = [
        heading(2, "Gains"),
        table(
            [""] + coords,
            [["$Lambda$ (diagonal, 1/s)"] + [esc(number(v)) for v in g["Lambda"]]],
            caption="$Lambda$: sliding surface $s = dot(q) - dot(q)_r$",
        ),
        table(
            ["$K_d$"] + [m(f"s_{k + 1}") for k in range(len(coords))] + (["unit"] if kd_units else []),
            kd_rows,
            align="l" + "r" * len(coords) + ("l" if kd_units else ""),
            caption="$K_d$: $tau = ... - K_d s$ ($K_d$ need not be symmetric); the unit of row i is the generalised "
            "force of $q_i$ per rate of $q_j$",
        ),
        paragraph(f'Eigenvalues of $op("sym")(K_d) = (K_d + K_d^T) / 2$: {esc(", ".join(map(number, eig)))} ({pd}).'),
    ]
    if g.get("K_lqr") is not None:
        out.append(k_table(g["K_lqr"], "K target", f"Target gains: the {esc(data.match_target)}; $u = -K (x - x_d)$"))
    text = "Linearisation of the USMC law at the operating point, $u = -K (x - x_d)$"
    out.append(k_table(g["K_linearized"], "K linearised", text))
    if data.gains_origin == "matched":
        matched = ", ".join(sym(data, c) for c in g.get("columns", []))
        exact = "yes" if g.get("exact") else "no"
        text = f"Residual {esc(scientific(g.get('residual')))}; exact: {exact}"
        out.append(paragraph(f"Matched columns: {matched}. {text}. The target is the {esc(data.match_target)}."))
    else:
        out.append(paragraph("Gains are explicit (no matching); K linearised is what they amount to near the point."))
    return out


def synthesis_section(data, figs: Figures) -> str:
    warnings = data.gains.get("warnings", [])
    out = [heading(1, "Synthesis", "sec-synthesis"), paragraph("The USMC law (thesis eq 7-9, 37):"), equation(LAW)]
    out += _underactuation(data) + _gain_tables(data) + [_eigenvalues(data, figs)]
    if warnings:
        out += [heading(2, "Warnings"), bullets([esc(w) for w in warnings])]
    return "".join(out)


def _eigenvalues(data, figs: Figures) -> str:
    g = data.gains
    sets = {"open loop": [[z.real, z.imag] for z in data.linear.linearisation.eigenvalues]}
    sets.update({k.replace("_", " "): v for k, v in g.get("closed_loop_eigenvalues", {}).items()})
    rows = [[esc(k), esc(eigenvalues_text(figures.as_complex(v)) or "-")] for k, v in sets.items()]
    out = [heading(2, "Closed-loop eigenvalues", "sec-eigenvalues")]
    loop = g.get("closed_loop") or {}
    if loop:
        out.append(paragraph(f"Continuous loop (linearised): *{esc(loop.get('verdict', '-'))}*."))
    out.append(table(["system", "eigenvalues (1/s)"], rows, align="ll", widths=["auto", "1fr"]))
    cont = figs.add(figures.plot_eigenvalues, sets, size=(HALF, 2.6))
    sampled = g.get("sampled") or {}
    lqr = " and the LQR target" if g.get("K_lqr") is not None else ""
    caption = f"Eigenvalues of A (open loop) and of A - B K for the linearised USMC law{lqr}"
    if not (sampled and sampled.get("eigenvalues")):
        return "".join(out + [figure(cont, caption + ".", width="60%")])
    rate = esc(number(sampled["rate"]))
    scan = sampled.get("min_stable_rate")
    out.append(
        paragraph(
            f"Sampled loop at {rate} Hz (zero-order hold, the plant and the law discretised "
            f"together): *{esc(sampled.get('verdict', '-'))}*, spectral radius "
            f"{esc(number(sampled.get('spectral_radius')))}; eigenvalues "
            f"{esc(eigenvalues_text(figures.as_complex(sampled['eigenvalues'])))}."
            + (f" Slowest stable rate (rate scan): {esc(number(scan))} Hz." if scan is not None else "")
        )
    )
    disc = figs.add(figures.plot_sampled_eigenvalues, float(sampled["rate"]), sampled["eigenvalues"], size=(HALF, 2.6))
    items = [(cont, "continuous loop, s-plane"), (disc, f"sampled loop at {rate} Hz, z-plane")]
    text = "; right: the sampled loop's eigenvalues against the unit circle (stable inside)."
    return "".join(out + [panels(items, caption + text)])
