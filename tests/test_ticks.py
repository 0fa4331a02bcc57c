"""usmc.reports.ticks against matplotlib, the reference it reproduces without being imported.

Every test draws seeded random views (numpy Generator) and compares the module's ticks, limits
and labels with those of a real matplotlib Axes (a ``Figure`` without pyplot, matplotlib's
default rcParams).  Tick locations and limits must agree to 1e-12 relative, labels must be
identical strings.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from usmc.errors import InputError
from usmc.reports import ticks

mpl = pytest.importorskip("matplotlib")
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

RTOL = 1e-12


@pytest.fixture(autouse=True)
def _default_rc() -> Iterator[None]:
    with mpl.rc_context():
        mpl.rcdefaults()
        yield


def _axes(width_in: float = 6.4, height_in: float = 4.8):
    fig = Figure(figsize=(width_in, height_in))
    return fig.add_axes((0.125, 0.11, 0.775, 0.77))


def _views(n: int, seed: int) -> list[tuple[float, float]]:
    """Views spanning 1e-8..1e8: positive, negative, straddling 0, and tiny widths at large values."""
    rng = np.random.default_rng(seed)
    views: list[tuple[float, float]] = [(1000.001, 1000.002), (0.0, 1.0), (-1.0, 1.0), (1e6, 1e6 + 1.5)]
    while len(views) < n:
        kind = rng.integers(5)
        centre = 10 ** rng.uniform(-8, 8)
        if kind == 0:  # one sign, width comparable to the value
            lo = centre * rng.uniform(-1, 1)
            hi = lo + centre * 10 ** rng.uniform(-2, 1)
        elif kind == 1:  # straddling zero
            lo, hi = -centre * rng.uniform(0.01, 1), centre * rng.uniform(0.01, 1)
        elif kind == 2:  # tiny width around a large value (offset notation)
            lo = centre * (1 + rng.uniform(0, 1))
            hi = lo + lo * 10 ** rng.uniform(-9, -3)
        elif kind == 3:  # entirely negative
            hi = -centre * rng.uniform(0.5, 1)
            lo = hi - centre * 10 ** rng.uniform(-5, 0.5)
        else:  # round ends at a large round value: ticks land on the edges up to rounding
            base, unit = float(10 ** rng.integers(3, 9)), float(10.0 ** rng.integers(-3, 1))
            lo = base + unit * int(rng.integers(1, 5))
            hi = lo + unit * int(rng.integers(1, 10))
        views.append((float(lo), float(hi)))
    return views


def _close(actual: np.ndarray, expected) -> None:
    expected = np.asarray(expected)
    assert actual.shape == expected.shape, (actual, expected)
    scale = float(np.max(np.abs(expected))) if len(expected) else 1.0
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=RTOL * scale)


def test_linear_ticks_match_maxnlocator() -> None:
    """linear_ticks == MaxNLocator(nbins, steps=[1, 2, 2.5, 5, 10]).tick_values to 1e-12 relative,
    for 400 random views and nbins 1..9 (ticks beyond the view included)."""
    rng = np.random.default_rng(11)
    for lo, hi in _views(400, seed=1):
        nbins = int(rng.integers(1, 10))
        expected = MaxNLocator(nbins, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
        _close(ticks.linear_ticks(lo, hi, nbins), expected)


def test_linear_ticks_by_hand() -> None:
    """Closed cases: [0, 1] in 5 bins steps by 0.2; [0, 7] in 3 bins steps by 2.5 (3 is no step)."""
    np.testing.assert_allclose(ticks.linear_ticks(0, 1, 5), [0, 0.2, 0.4, 0.6, 0.8, 1.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ticks.linear_ticks(0, 7, 3), [0, 2.5, 5, 7.5], rtol=0, atol=1e-15)


def test_tick_space_matches_axis() -> None:
    """tick_space(length, size, axis) == clip(Axis.get_tick_space(), 1, 9) on real Axes of several
    sizes and tick-label sizes, and the Axes' own AutoLocator then places linear_ticks(view, it)."""
    rng = np.random.default_rng(3)
    for _ in range(40):
        w, h = rng.uniform(1.0, 9.0, size=2)
        size = float(rng.choice([6, 7, 8, 9, 10, 12]))
        fig = Figure(figsize=(w, h))
        ax = fig.add_axes((0.1, 0.1, 0.8, 0.7))
        ax.tick_params(labelsize=size)
        lo, hi = sorted(rng.uniform(-50, 50, size=2))
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        for name, axis, length in (("x", ax.xaxis, 0.8 * w * 72), ("y", ax.yaxis, 0.7 * h * 72)):
            n = ticks.tick_space(length, size, name)
            assert n == int(np.clip(axis.get_tick_space(), 1, 9)), (name, w, h, size)
            _close(ticks.linear_ticks(lo, hi, n), axis.get_majorticklocs())


def test_format_linear_matches_scalar_formatter() -> None:
    """format_linear(linear_ticks(view), view) gives exactly the labels and offset text of the default
    ScalarFormatter of an Axes with that view (offset, order of magnitude, U+2212 minus)."""
    ax = _axes()
    rng = np.random.default_rng(5)
    seen_offset = seen_sci = False
    for lo, hi in _views(400, seed=2):
        locs = ticks.linear_ticks(lo, hi, int(rng.integers(1, 10)))
        ax.set_xlim(lo, hi)
        fmt = ax.xaxis.get_major_formatter()
        expected = fmt.format_ticks(locs)
        labels, offset = ticks.format_linear(locs, lo, hi)
        assert (labels, offset) == (expected, fmt.get_offset()), (lo, hi)
        seen_offset |= "+" in offset
        seen_sci |= offset.startswith("1e")
    assert seen_offset and seen_sci  # both notations were exercised


def test_format_linear_examples() -> None:
    """Two hand-checked cases: plain decimals with a minus sign, and a 1e-5 scale factor."""
    assert ticks.format_linear([-0.5, 0.0, 0.5, 1.0], -0.5, 1.0) == (["\u22120.5", "0.0", "0.5", "1.0"], "")
    assert ticks.format_linear([1e-5, 2e-5], 1e-5, 2e-5) == (["1", "2"], "1e\u22125")


@pytest.mark.parametrize("scale", ["linear", "log", "symlog"])
def test_auto_limits_match_autoscale(scale: str) -> None:
    """auto_limits(dmin, dmax, scale) == the xlim that ax.plot autoscales to (default margins,
    'data' mode) to 1e-12 relative, including zero-width data ranges."""
    rng = np.random.default_rng({"linear": 7, "log": 8, "symlog": 9}[scale])
    cases = [(5.0, 5.0), (0.0, 0.0), (1.0, 10.0), (3e-4, 3e-4)] if scale != "symlog" else [(0.0, 0.0), (-30.0, 2.0)]
    for _ in range(60):
        if scale == "log":
            lo = 10 ** rng.uniform(-8, 8)
            cases.append((lo, lo * 10 ** rng.uniform(0, 6)))
        else:
            lo, hi = _views(5, seed=int(rng.integers(1 << 30)))[-1]
            cases.append((lo, hi))
    ax = _axes()
    if scale == "symlog":
        ax.set_xscale("symlog", linthresh=1.0)
    else:
        ax.set_xscale(scale)
    for dmin, dmax in cases:
        if scale == "log" and dmin <= 0:
            continue
        for line in list(ax.lines):
            line.remove()
        ax.relim()
        ax.plot([dmin, dmax], [1.0, 2.0])
        _close(np.array(ticks.auto_limits(dmin, dmax, scale)), np.array(ax.get_xlim()))


def _log_views(n: int, seed: int) -> list[tuple[float, float]]:
    rng = np.random.default_rng(seed)
    # (2.1, 2.9) and (0.95, 1.05): the minor ticks fall back to linear ones (one of them on the
    # major tick 1, which is removed).
    views = [(1.0, 10.0), (2.1, 2.9), (0.95, 1.05), (9.8, 10.3), (0.5, 0.9), (1e-3, 1e3), (1e-12, 1e12)]
    while len(views) < n:
        lo = 10 ** rng.uniform(-10, 10)
        views.append((lo, lo * 10 ** rng.choice([rng.uniform(0.02, 1), rng.uniform(1, 30)])))
    return views


def test_log_ticks_and_labels_match_log_axis() -> None:
    """log_ticks(view, tick_space) == (get_majorticklocs, get_minorticklocs) of a log Axes with that
    view to 1e-12 relative (few and many decades, the linear fallback inside one decade), and
    format_log(major) == its LogFormatterSciNotation labels exactly."""
    rng = np.random.default_rng(13)
    ax = _axes()
    ax.set_xscale("log")
    for lo, hi in _log_views(150, seed=4):
        w = float(rng.uniform(1.0, 9.0))
        ax.get_figure().set_size_inches(w, 4.8)
        ax.set_xlim(lo, hi)
        n = ticks.tick_space(0.775 * w * 72, 10.0, "x")
        major, minor = ticks.log_ticks(lo, hi, n)
        expected_major = np.asarray(ax.xaxis.get_majorticklocs())
        _close(major, expected_major)
        _close(minor, np.asarray(ax.xaxis.get_minorticklocs()))
        assert ticks.format_log(major) == ax.xaxis.get_major_formatter().format_ticks(expected_major)


def test_format_log_examples() -> None:
    """The documented forms: 1e-3, 1 and 10 as decades."""
    assert ticks.format_log([1e-3, 1.0, 10.0]) == [
        r"$\mathdefault{10^{-3}}$",
        r"$\mathdefault{10^{0}}$",
        r"$\mathdefault{10^{1}}$",
    ]


@pytest.mark.parametrize("linthresh", [1.0, 0.01])
def test_symlog_matches_symlog_axis(linthresh: float) -> None:
    """symlog_ticks(view, linthresh) == get_majorticklocs of a symlog Axes (ticks beyond the view
    included, 1e-12 relative); format_symlog of those inside the view == its formatter's labels;
    symlog_transform and symlog_inverse == the axis transform and its inverse (1e-12 relative)."""
    ax = _axes()
    ax.set_xscale("symlog", linthresh=linthresh)
    rng = np.random.default_rng(17)
    views = [(-10.0, 10.0), (-0.5 * linthresh, 0.8 * linthresh), (0.2, 5.0), (-1e6, -3.0), (-1e30, 1e30)]
    while len(views) < 120:
        a, b = sorted(rng.choice([-1, 1], size=2) * 10 ** rng.uniform(-4, 8, size=2))
        views.append((float(a), float(b)))
    for lo, hi in views:
        ax.set_xlim(lo, hi)
        expected = np.asarray(ax.xaxis.get_majorticklocs())
        got = ticks.symlog_ticks(lo, hi, linthresh)
        _close(got, expected)
        inside = expected[(expected >= lo) & (expected <= hi)]
        assert ticks.format_symlog(inside) == ax.xaxis.get_major_formatter().format_ticks(inside), (lo, hi)
        x = np.linspace(lo, hi, 7)
        transform = ax.xaxis.get_transform()
        _close(ticks.symlog_transform(x, linthresh), transform.transform(x))
        y = transform.transform(x)
        _close(ticks.symlog_inverse(y, linthresh), transform.inverted().transform(y))


def test_symlog_transform_closed_form() -> None:
    """Linear 10/9 x inside the band, t (10/9 + log10(|x|/t)) sign(x) outside, continuous at +-t."""
    t = 2.0
    x = np.array([-200.0, -2.0, 0.0, 1.0, 2.0, 20.0])
    expected = np.array([-(10 / 9 + 2) * t, -10 / 9 * t, 0.0, 10 / 9, 10 / 9 * t, (10 / 9 + 1) * t])
    np.testing.assert_allclose(ticks.symlog_transform(x, t), expected, rtol=1e-14, atol=1e-15)
    assert float(ticks.symlog_transform(3.0, 1.0)) == pytest.approx(10 / 9 + np.log10(3.0), rel=1e-14)
    assert ticks.format_symlog([0.0, -10.0]) == [r"$\mathdefault{0}$", r"$\mathdefault{-10^{1}}$"]


def test_bad_input_raises_input_error() -> None:
    """Non-positive log views, unknown axes and scales are InputError with a one-line message."""
    with pytest.raises(InputError, match="log_ticks: view"):
        ticks.log_ticks(0.0, 10.0, 5)
    with pytest.raises(InputError, match="tick_space: axis 'z'"):
        ticks.tick_space(300.0, 10.0, "z")
    with pytest.raises(InputError, match="auto_limits: scale 'logit'"):
        ticks.auto_limits(1.0, 2.0, "logit")
    with pytest.raises(InputError, match="auto_limits: data minimum"):
        ticks.auto_limits(-1.0, 2.0, "log")
    with pytest.raises(InputError, match="symlog_ticks: linthresh"):
        ticks.symlog_ticks(-1.0, 1.0, 0.0)
