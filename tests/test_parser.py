"""The restricted expression parser: values against numpy, errors with positions, limits, fuzzing."""

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usmc.errors import ExpressionError, UsmcError
from usmc.models.expr import MAX_DEPTH, parse_assignments, parse_expression, parse_number

X, Y = ca.SX.sym("x"), ca.SX.sym("y")
NAMES = {"x": X, "y": Y}


def value(text, x=0.7, y=-1.3):
    return float(ca.Function("f", [X, Y], [parse_expression(text, NAMES)])(x, y))


@pytest.mark.parametrize(
    "text,expected",
    [
        ("1 + 2*3", 7.0),
        ("2**3**2", 2.0**9),  # right-associative
        ("2^3^2", 2.0**9),
        ("-2**2", -4.0),  # power binds tighter than unary minus, as in Python
        ("(-2)**2", 4.0),
        ("2**-1", 0.5),
        ("7/2/2", 1.75),
        ("1 - 2 - 3", -4.0),
        ("+-+1", -1.0),
        ("pi/2", math.pi / 2),
        (".5e1", 5.0),
        ("3.", 3.0),
        ("atan2(1, -1)", math.atan2(1, -1)),
        ("abs(-3) + sqrt(16) + exp(0) + log(1)", 8.0),
        ("sinh(0.3) + cosh(0.3) - tanh(0.3)", math.sinh(0.3) + math.cosh(0.3) - math.tanh(0.3)),
        ("asin(0.5) + acos(0.5) + atan(1)", math.asin(0.5) + math.acos(0.5) + math.atan(1)),
    ],
)
def test_constant_values_match_python(text, expected):
    assert parse_number(text) == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize(
    "text,fn",
    [
        ("x**2 + y", lambda x, y: x**2 + y),
        ("x^3 - 2*x*y", lambda x, y: x**3 - 2 * x * y),
        ("x**2.5", lambda x, y: x**2.5),
        ("sin(x)*cos(y) / (1 + x**2)", lambda x, y: np.sin(x) * np.cos(y) / (1 + x**2)),
        ("-x**-2", lambda x, y: -(x**-2.0)),
        ("atan2(y, x) + abs(y)", lambda x, y: np.arctan2(y, x) + abs(y)),
        ("x**0 + x**1 + x**8", lambda x, y: 1 + x + x**8),
        ("exp(-x) * (x - y)^2", lambda x, y: np.exp(-x) * (x - y) ** 2),
    ],
)
def test_symbolic_values_match_numpy(text, fn):
    assert value(text) == pytest.approx(fn(0.7, -1.3), rel=1e-14)


@pytest.mark.parametrize(
    "text,position,message",
    [
        ("x + z", 4, "unknown name 'z'"),
        ("eval(x)", 0, "call of 'eval' is not allowed"),
        ("__import__('os')", 0, "call of '__import__' is not allowed"),
        ("x.__class__", 1, "unexpected character"),
        ("x +* 2", 3, "unexpected '\\*'"),
        ("x 2", 2, "unexpected '2'"),
        ("sin(x", 5, "expected '\\)'"),
        ("sin x", 0, "function 'sin' used without arguments"),
        ("sin", 0, "used without arguments"),
        ("atan2(x)", 0, "takes 2 argument"),
        ("sin(x, y)", 0, "takes 1 argument"),
        ("", 0, "empty expression"),
        ("   ", 0, "empty expression"),
        ("x $ 2", 2, "unexpected character"),
        ("()", 1, "unexpected '\\)'"),
        ("x = 1", 2, "unexpected character"),
        ("[x]", 0, "unexpected character"),
        ("'x'", 0, "unexpected character"),
        ("x // 2", 3, "unexpected '/'"),
    ],
)
def test_syntax_errors_carry_positions(text, position, message):
    with pytest.raises(ExpressionError, match=message) as info:
        parse_expression(text, NAMES)
    assert info.value.position == position


@pytest.mark.parametrize(
    "text,message",
    [
        ("1/0", "division by zero"),
        ("0/0", "division by zero"),
        ("x/0", "division by zero"),
        ("x/(1-1)", "division by zero"),
        ("1e999", "too large"),
        ("1e999-1e999", "too large"),
        ("-1e309*x", "too large"),
        ("1" * 400, "too large"),
        ("sqrt(-1)", "not finite"),
        ("log(0)", "not finite"),
        ("log(-1) + x", "not finite"),
        ("asin(2)", "not finite"),
        ("exp(1000)", "not finite"),
        ("9**9**9**9", "not finite"),
        ("2^2^2^2^2^2", "not finite"),
        ("(-8)**(1/3)", "not finite"),
        ("1e200*1e200", "not finite"),
        ("x + 10**400", "not finite"),
    ],
)
def test_non_finite_constants_are_errors(text, message):
    with pytest.raises(ExpressionError, match=message):
        parse_expression(text, NAMES)


@pytest.mark.parametrize("bad", [float("inf"), float("nan"), -float("inf"), 10**400, True, None, [1.0], {"a": 1}])
def test_non_finite_or_non_numeric_values_are_errors(bad):
    with pytest.raises(ExpressionError):
        parse_expression(bad, NAMES)


@pytest.mark.parametrize(
    "text",
    [
        "(" * (MAX_DEPTH + 1) + "1" + ")" * (MAX_DEPTH + 1),
        "-" * (MAX_DEPTH + 1) + "1",
        "sin(" * (MAX_DEPTH + 1) + "x" + ")" * (MAX_DEPTH + 1),
        "2^" * (MAX_DEPTH + 1) + "1",
        "(" * 4000 + "1" + ")" * 4000,  # far beyond the recursion limit
        "-(" * 3000 + "x" + ")" * 3000,
    ],
)
def test_nesting_beyond_the_limit_is_an_error_not_a_recursion_error(text):
    with pytest.raises(ExpressionError, match=f"deeper than {MAX_DEPTH}"):
        parse_expression(text, NAMES)


def test_nesting_at_the_limit_parses():
    assert value("(" * MAX_DEPTH + "x" + ")" * MAX_DEPTH) == pytest.approx(0.7)
    assert value("-" * MAX_DEPTH + "x") == pytest.approx(0.7)  # an even number of signs
    assert parse_number("1^" * MAX_DEPTH + "1") == 1.0


def _machine_written(terms: int) -> tuple[str, float]:
    """A long sum as a symbolic tool writes it (17-digit coefficients), and its value at x = 0.7
    computed term by term."""
    parts, total = [], 0.0
    for i in range(1, terms + 1):
        c = f"{i / 7919:.17f}"
        parts.append(f"{c}*x*cos({i % 5}*x)")
        total += float(c) * 0.7 * math.cos((i % 5) * 0.7)
    return "+".join(parts), total


@pytest.mark.parametrize("terms", [3500, pytest.param(35000, marks=pytest.mark.slow)])
def test_machine_written_expressions_of_100k_characters_and_more_load(terms):
    text, expected = _machine_written(terms)
    assert len(text) >= 100_000 * (terms // 3500)
    assert value(text) == pytest.approx(expected, rel=1e-12)


def test_token_limit_refuses_at_the_token_over_it(monkeypatch):
    monkeypatch.setattr("usmc.models.expr.MAX_TOKENS", 1000)
    assert value("+".join(["x"] * 500)) == pytest.approx(0.7 * 500)  # 999 tokens
    with pytest.raises(ExpressionError, match="more than 1000 tokens") as err:
        parse_expression("+".join(["x"] * 10**6), NAMES)
    assert err.value.position == 1000  # the 1001st token: the rest of the text is never scanned


def test_deep_nesting_is_refused_before_the_rest_is_read():
    with pytest.raises(ExpressionError, match=f"deeper than {MAX_DEPTH}") as err:
        parse_expression("(" * 10**7 + "x" + ")" * 10**7, NAMES)
    assert err.value.position == MAX_DEPTH


def test_length_limit(monkeypatch):
    monkeypatch.setattr("usmc.models.expr.MAX_LENGTH", 100)
    assert value("+".join(["x"] * 50)) == pytest.approx(35.0)  # 99 characters
    with pytest.raises(ExpressionError, match="at most 100"):
        parse_expression("+".join(["x"] * 51), NAMES)


@pytest.mark.parametrize(
    "text,expected",
    [
        ("theta=pi/2, psi_dot=-2e-1", {"theta": math.pi / 2, "psi_dot": -0.2}),
        ("a=1", {"a": 1.0}),
        (" a = 2^10 , b=sqrt(2) ", {"a": 1024.0, "b": math.sqrt(2)}),
        ("", {}),
    ],
)
def test_assignments(text, expected):
    assert parse_assignments(text) == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize(
    "text,message",
    [
        ("theta", "theta: .*not name=value|not name=value"),
        ("x=theta", "x: position 2: unknown name 'theta'"),
        ("theta=1e999-1e999", "theta: position 6: number 1e999 is too large"),
        ("theta=1/0", "theta: position 7: division by zero"),
        ("a=1,theta=0/0", "theta: position 11: division by zero"),
        ("theta=sqrt(-1)", "theta: .*not finite"),
        ("theta=log(0)", "theta: .*not finite"),
        ("m=" + "9" * 400, "m: .*too large"),
        ("a=1,a=2", "'a' is given twice"),
        ("a=", "empty value"),
        ("1a=2", "is not a name"),
    ],
)
def test_bad_assignments_name_the_key(text, message):
    with pytest.raises(ExpressionError, match=message):
        parse_assignments(text, "values")


# ------------------------------------------------------------------ property tests
ALPHABET = "xyz019.eE+-*/^(),_ sqrtincolgabpe\t"


def _parses_or_raises(text):
    try:
        out = parse_expression(text, NAMES)
    except UsmcError as err:
        assert isinstance(err, ExpressionError)
        assert 0 <= err.position <= len(text)
        assert "\n" not in str(err)
        return
    assert out.shape == (1, 1)
    if out.is_constant():
        assert math.isfinite(float(out))


@settings(max_examples=400, deadline=2000)
@given(st.text(alphabet=ALPHABET, max_size=120))
def test_random_strings_parse_or_raise_the_usmc_error(text):
    _parses_or_raises(text)


@settings(max_examples=200, deadline=2000)
@given(st.text(max_size=60))
def test_random_unicode_parses_or_raises_the_usmc_error(text):
    _parses_or_raises(text)


_atoms = st.one_of(
    st.sampled_from(["x", "y", "pi", "0", "1", "2", "9", "0.5", "1e308", "1e-308", "1e999"]),
    st.integers(0, 10**30).map(str),
)


def _grow(inner):
    return st.one_of(
        st.tuples(inner, st.sampled_from(["+", "-", "*", "/", "**", "^"]), inner).map(lambda t: f"{t[0]}{t[1]}{t[2]}"),
        inner.map(lambda e: f"({e})"),
        inner.map(lambda e: f"-{e}"),
        st.tuples(st.sampled_from(["sin", "cos", "exp", "log", "sqrt", "abs", "asin", "tanh"]), inner).map(
            lambda t: f"{t[0]}({t[1]})"
        ),
        st.tuples(inner, inner).map(lambda t: f"atan2({t[0]}, {t[1]})"),
    )


@settings(max_examples=300, deadline=2000)
@given(st.recursive(_atoms, _grow, max_leaves=60))
def test_grammar_expressions_parse_or_raise_the_usmc_error(text):
    _parses_or_raises(text)


@settings(max_examples=50, deadline=2000)
@given(st.integers(1, 3 * MAX_DEPTH), st.sampled_from(["({})", "-{}", "sin({})", "2^{}"]))
def test_deep_nesting_parses_or_raises_the_usmc_error(depth, wrap):
    text = "x"
    for _ in range(depth):
        text = wrap.format(text)
    _parses_or_raises(text)
