"""The documentation inside the repository: self-contained, its TOML parses, the files and commands
it names exist, and the conventions it states hold for the derived models (docs/conventions.md)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from usmc.commands.models import COMMON_CONVENTIONS, CONVENTIONS
from usmc.models import builtin_names, get_model

ROOT = Path(__file__).resolve().parent.parent
DOCS = sorted((ROOT / "docs").glob("*.md"))
README = ROOT / "README.md"
# Split so that this file does not match its own search.
FORBIDDEN = ["SP" + "EC", r"\.\./sha" + "red", "STYLE " + "practice", "the " + "issue"]


def _words(path: Path) -> str:
    return " ".join(path.read_text().split())


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="needs a git checkout")
def test_no_pointer_outside_the_repository():
    """README, docs, code and tests never point to files a user who clones the repository lacks."""
    args = ["git", "grep", "--untracked", "-n", "-I"]
    for pattern in FORBIDDEN:
        args += ["-e", pattern]
    out = subprocess.run([*args, "--", "usmc", "tests", "README.md", "docs"], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode in (0, 1), out.stderr
    assert out.stdout == "", "pointers outside the repository:\n" + out.stdout


def _toml_blocks(text: str) -> list[str]:
    return re.findall(r"```toml\n(.*?)```", text, flags=re.S)


def test_every_toml_block_in_the_docs_parses():
    count = 0
    for path in [*DOCS, README]:
        for i, block in enumerate(_toml_blocks(path.read_text())):
            try:
                tomllib.loads(block)
            except tomllib.TOMLDecodeError as err:
                pytest.fail(f"{path.name}: toml block {i + 1}: {err}")
            count += 1
    assert count >= 2  # at least the model-file and design-file examples


def test_every_example_file_named_in_the_docs_exists():
    named = set()
    for path in [*DOCS, README]:
        named |= set(re.findall(r"examples/[A-Za-z0-9_./-]*[A-Za-z0-9_-]\.(?:toml|csv|py)", path.read_text()))
    assert named, "the docs name no example file"
    missing = sorted(p for p in named if not (ROOT / p).is_file())
    assert not missing, f"named in the docs but missing: {missing}"


def test_every_doc_file_named_exists():
    named = set()
    for path in [*DOCS, README]:
        named |= set(re.findall(r"docs/[a-z-]+\.md", path.read_text()))
    assert {"docs/model-file.md", "docs/design-file.md", "docs/conventions.md"} <= named
    assert not sorted(p for p in named if not (ROOT / p).is_file())


def _registered_commands() -> set[str]:
    import typer.main

    from usmc.cli import app

    return set(typer.main.get_command(app).commands)  # type: ignore[attr-defined]


def test_every_command_in_the_readme_exists():
    text = README.read_text()
    blocks = "\n".join(re.findall(r"```(?:sh|console|bash)?\n(.*?)```", text, flags=re.S))
    named = set(re.findall(r"(?m)^\s*(?:\.venv/bin/)?usmc ([a-z][a-z-]*)", blocks))
    named |= set(re.findall(r"`(?:\.venv/bin/)?usmc ([a-z][a-z-]*)", text))
    registered = _registered_commands()
    assert named, "no usmc command in the README's code blocks"
    assert not sorted(named - registered), f"README names commands that do not exist: {sorted(named - registered)}"
    undocumented = sorted(c for c in registered if f"usmc {c}" not in text)
    assert not undocumented, f"commands missing from the README: {undocumented}"


def test_readme_lists_every_exit_code():
    text = README.read_text()
    for code in ("0", "1", "2", "3", "4", "130", "143"):
        assert re.search(rf"(?m)^\|\s*`?{code}`?\s*\|", text), f"exit code {code} is not in the README's table"


def test_bibliography_entry_is_the_same_in_readme_and_docs():
    title = "Sliding Mode Control Trajectory Tracking Implementation on Underactuated Dynamic Systems"
    assert title in _words(README)
    for name in ("conventions.md", "thesis-errata.md"):
        assert title in _words(ROOT / "docs" / name)


# ---------------------------------------------------------------- conventions: one text, checked


def test_conventions_doc_states_every_sentence_of_usmc_models():
    doc = _words(ROOT / "docs" / "conventions.md")
    assert set(CONVENTIONS) == set(builtin_names())
    for name, lines in CONVENTIONS.items():
        assert f"`{name}`" in doc
        for line in lines:
            assert " ".join(line.split()) in doc, f"{name}: {line!r} is not in docs/conventions.md"
    for line in COMMON_CONVENTIONS:
        assert " ".join(line.split()) in doc


def _fn(model, name, **kw):
    return np.array(model.dynamics.functions[name](**kw)[name], dtype=float)


def test_cart_pole_conventions_hold():
    """Mm includes the pendulum (M11 = Mm), l is twice the centre-of-mass distance and positive theta
    leans toward -x (M12 = -m_p (l/2) cos(theta)), J is about the pivot (M22 = J), upright is unstable."""
    m = get_model("cart-pole")
    v = m.defaults
    p = m.p_vector()
    th = 0.4
    M = _fn(m, "M", q=[0.0, th], p=p)
    assert M[0, 0] == pytest.approx(v["Mm"], abs=1e-14)
    assert M[0, 1] == pytest.approx(-v["m_p"] * (v["l"] / 2) * np.cos(th), abs=1e-14)
    assert M[1, 1] == pytest.approx(v["J"], abs=1e-14)
    G = _fn(m, "G", q=[0.0, th], p=p).ravel()
    assert G[1] == pytest.approx(-v["m_p"] * v["g"] * (v["l"] / 2) * np.sin(th), abs=1e-14)  # falls further
    assert _fn(m, "B", q=[0.0, th], p=p).ravel() == pytest.approx([1.0, 0.0])


def test_segbot_holonomic_conventions_hold():
    """Positive theta leans toward +x: M12 = m_p R h_c cos(theta) > 0; two wheels of mass m_w."""
    m = get_model("segbot-holonomic")
    v = m.defaults
    th = 0.3
    M = _fn(m, "M", q=[0.0, th], p=m.p_vector())
    assert M[0, 1] == pytest.approx(v["m_p"] * v["R"] * v["h_c"] * np.cos(th), abs=1e-14)
    assert M[0, 0] == pytest.approx((2 * 1.5 * v["m_w"] + v["m_p"]) * v["R"] ** 2, abs=1e-14)
    assert _fn(m, "B", q=[0.0, th], p=m.p_vector()).ravel() == pytest.approx([1.0, -1.0 / v["N"]])


def test_rolling_wheel_conventions_hold():
    m = get_model("rolling-wheel")
    R = m.defaults["R"]
    phi, psid = 0.7, 2.0
    qe = _fn(m, "qe_dot", q=[0.0, 0.0, phi], q_dot=[psid, 0.0, 0.0], p=m.p_vector()).ravel()
    assert qe == pytest.approx([R * psid * np.cos(phi), R * psid * np.sin(phi)], abs=1e-14)
    assert _fn(m, "B", q=[0.0, 0.0, phi], p=m.p_vector()) == pytest.approx(np.array([[1, 0], [0, 1], [0, 0]]))
    assert m.c_choice == "christoffel+skew"


@pytest.mark.parametrize("name", ["segbot", "segbot-hw"])
def test_segbot_conventions_hold(name):
    """phi = R (psi_r - psi_l) / W; X_dot = R/2 (psi_r_dot + psi_l_dot) cos(phi); lean forward is +theta."""
    m = get_model(name)
    v = m.defaults
    R, W = v["R"], v["W"]
    q = [0.4, -0.2, 0.0]
    phi = R * (q[0] - q[1]) / W
    qe = _fn(m, "qe_dot", q=q, q_dot=[1.0, 1.0, 0.0], p=m.p_vector()).ravel()
    assert qe == pytest.approx([R * np.cos(phi), R * np.sin(phi)], abs=1e-14)
    # Leaning forward (theta_dot > 0) while the wheels advance couples positively: M13 > 0 at rest.
    M = _fn(m, "M", q=[0.0, 0.0, 0.0], p=m.p_vector())
    assert M[0, 2] > 0 and M[1, 2] > 0
    body = 1.0 / v["N"] if name == "segbot" else 1.0
    assert _fn(m, "B", q=q, p=m.p_vector())[2] == pytest.approx([-body, -body])


@pytest.mark.parametrize("name,joint", [("acrobot", 1), ("pendubot", 0)])
def test_double_pendulum_conventions_hold(name, joint):
    """I1, I2 about the centres of mass: M22 = I2 + m2 lc2^2; M11 at q2 = pi/2 adds m2 l1^2; hanging is q = 0."""
    m = get_model(name)
    v = m.defaults
    M = _fn(m, "M", q=[0.0, np.pi / 2], p=m.p_vector())
    assert M[1, 1] == pytest.approx(v["I2"] + v["m2"] * v["lc2"] ** 2, abs=1e-14)
    expected = v["I1"] + v["m1"] * v["lc1"] ** 2 + v["I2"] + v["m2"] * (v["l1"] ** 2 + v["lc2"] ** 2)
    assert M[0, 0] == pytest.approx(expected, abs=1e-14)
    assert _fn(m, "G", q=[0.0, 0.0], p=m.p_vector()).ravel() == pytest.approx([0.0, 0.0], abs=1e-14)
    B = np.zeros(2)
    B[joint] = 1.0
    assert _fn(m, "B", q=[0.0, 0.0], p=m.p_vector()).ravel() == pytest.approx(B)


def test_models_name_json_has_the_documented_keys():
    out = subprocess.run(
        [sys.executable, "-m", "usmc", "models", "cart-pole", "--json"], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert {"name", "coordinates", "inputs", "parameters", "eliminated", "conventions"} <= set(data)
    assert data["parameters"]["l"] == {"default": 0.7, "unit": "m"}
    assert data["eliminated"] == [] and data["coordinates"] == ["x", "theta"]
    assert CONVENTIONS["cart-pole"][2] in data["conventions"]


def test_models_name_unknown_is_a_one_line_error():
    out = subprocess.run(
        [sys.executable, "-m", "usmc", "models", "no-such-model"], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1 and "no-such-model" in out.stderr


# ---------------------------------------------------------------- errata without another home


def test_table12_k3_is_twice_sqrt_k2():
    """Table 12's k3 column is 2 sqrt(k2) (6-7 digits as printed), not eq 126's sqrt(k2); usmc's
    default k3 is 2 sqrt(k2) (docs/thesis-errata.md)."""
    from usmc.synth.design.spec import NavigationSpec

    table12 = [(1, 2.0), (30, 10.95445), (5, 4.472136), (50, 14.14214)]  # (k2, k3) as printed
    for k2, k3 in table12:
        assert k3 == pytest.approx(2 * np.sqrt(k2), abs=5e-6)
        assert k3 != pytest.approx(np.sqrt(k2), rel=0.1)
    spec = NavigationSpec.from_table({"k2": 5.0})
    assert spec.k[2] == pytest.approx(2 * np.sqrt(5.0), rel=1e-15)


def test_import_usmc_does_not_import_casadi():
    code = "import sys, usmc; assert 'casadi' not in sys.modules, 'casadi'; print(usmc.__version__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert re.fullmatch(r"\d+\.\d+\.\d+\S*", out.stdout.strip())


def test_public_api_names_resolve():
    import usmc

    assert {"Model", "Symbols", "get_model", "load_model", "load_design", "synthesize", "simulate"} <= set(usmc.__all__)
    for name in usmc.__all__:
        assert getattr(usmc, name) is not None, name
    with pytest.raises(AttributeError):
        usmc.no_such_name  # noqa: B018
