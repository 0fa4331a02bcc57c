"""Axis ticks and tick labels for the report's figures, as matplotlib's defaults place them.

The report's plotting layer draws its axes itself; this module decides where the ticks go and
what their labels say.  Each function reproduces one default matplotlib (3.x) component step
for step, so that the floating-point results agree and a figure drawn here has the ticks a
matplotlib figure of the same size would have: ``Axis.get_tick_space`` (:func:`tick_space`),
``AutoLocator`` (:func:`linear_ticks`), ``Axes.autoscale_view`` (:func:`auto_limits`),
``ScalarFormatter`` (:func:`format_linear`), ``LogLocator`` (:func:`log_ticks`),
``LogFormatterSciNotation`` (:func:`format_log`, :func:`format_symlog`),
``SymmetricalLogLocator`` and ``SymmetricalLogTransform`` (:func:`symlog_ticks`,
:func:`symlog_transform`, :func:`symlog_inverse`).

Only numpy and the standard library are imported: matplotlib's import alone costs a second.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable

import numpy as np

from usmc.errors import InputError

__all__ = [
    "auto_limits",
    "format_linear",
    "format_log",
    "format_symlog",
    "linear_ticks",
    "log_ticks",
    "symlog_ticks",
    "symlog_inverse",
    "symlog_transform",
    "tick_space",
]

#: The step multiples of matplotlib's ``AutoLocator``, with its extended staircase: the steps
#: times 0.1, the steps, and 10 times the second step (``MaxNLocator._staircase``).
_STEPS = np.array([1.0, 2.0, 2.5, 5.0, 10.0])
_STAIRCASE = np.concatenate([0.1 * _STEPS[:-1], _STEPS, [10 * _STEPS[1]]])

#: ``axes.formatter.limits``: scientific notation when the exponent is <= -5 or >= 6.
_POWER_LIMITS = (-5, 6)
#: ``axes.formatter.offset_threshold``: an offset is used only if it saves at least 4 digits.
_OFFSET_THRESHOLD = 4
#: ``axes.formatter.min_exponent``: log labels below this exponent are written out plainly.
_MIN_EXPONENT = 0
_MINUS = "\N{MINUS SIGN}"
_SCALES = ("linear", "log", "symlog")


def _nonsingular(vmin: float, vmax: float, expander: float = 0.001, tiny: float = 1e-15) -> tuple[float, float]:
    """Widen a range too narrow for floating point (``matplotlib.transforms._nonsingular``)."""
    if not (math.isfinite(vmin) and math.isfinite(vmax)):
        return -expander, expander
    if vmax < vmin:
        vmin, vmax = vmax, vmin
    vmin, vmax = float(vmin), float(vmax)
    maxabsvalue = max(abs(vmin), abs(vmax))
    if maxabsvalue < (1e6 / tiny) * np.finfo(float).tiny:
        vmin, vmax = -expander, expander
    elif vmax - vmin <= maxabsvalue * tiny:
        if vmax == 0 and vmin == 0:
            vmin, vmax = -expander, expander
        else:
            vmin -= expander * abs(vmin)
            vmax += expander * abs(vmax)
    return vmin, vmax


def _check_linthresh(where: str, linthresh: float) -> None:
    if not (linthresh > 0 and math.isfinite(linthresh)):
        raise InputError(f"{where}: linthresh {linthresh!r} (expected a positive number)")


def tick_space(length_pt: float, label_size_pt: float, axis: str) -> int:
    """Number of tick intervals the 'auto' locator allows on an axis of that length.

    An x axis allows one tick label per three font sizes (labels are assumed at most 3:1 wide),
    a y axis one per two font sizes: ``floor(length / (k * size))`` with ``k`` 3 or 2, then
    clipped to ``[1, 9]`` as ``MaxNLocator(nbins='auto')`` clips it.

    Parameters
    ----------
    length_pt, label_size_pt : float
        Length of the axis and font size of its tick labels, points (1/72 inch).
    axis : {"x", "y"}
        Which axis.

    Returns
    -------
    int
        Intervals, 1..9 (a log axis clips it to ``[2, 9]``: :func:`log_ticks` does that).
    """
    if axis not in ("x", "y"):
        raise InputError(f"tick_space: axis {axis!r} is not an axis (expected 'x' or 'y')")
    if not (label_size_pt > 0 and math.isfinite(label_size_pt)):
        raise InputError(f"tick_space: label size {label_size_pt!r} pt (expected a positive number)")
    size = label_size_pt * (3 if axis == "x" else 2)
    return int(np.clip(int(np.floor(length_pt / size)), 1, 9))


def _scale_range(vmin: float, vmax: float, n: int) -> tuple[float, float]:
    """Power-of-ten step scale and offset of a range (``matplotlib.ticker.scale_range``)."""
    dv = abs(vmax - vmin)
    meanv = (vmax + vmin) / 2
    offset = 0.0 if abs(meanv) / dv < 100 else math.copysign(10 ** (math.log10(abs(meanv)) // 1), meanv)
    return 10 ** (math.log10(dv / n) // 1), offset


def _edge_tolerance(step: float, offset: float) -> float:
    """Slop for a tick landing on an edge; larger when the offset dwarfs the step."""
    if offset == 0:
        return 1e-10
    digits = np.log10(abs(offset) / step)
    return float(min(0.4999, max(1e-10, 10 ** (digits - 12))))


def _edge_le(x: float, step: float, tol: float) -> float:
    """Largest ``n`` with ``n * step <= x`` up to the tolerance."""
    d, m = divmod(x, step)
    return d + 1 if abs(m / step - 1) < tol else d


def _edge_ge(x: float, step: float, tol: float) -> float:
    """Smallest ``n`` with ``n * step >= x`` up to the tolerance."""
    d, m = divmod(x, step)
    return d if abs(m / step) < tol else d + 1


def linear_ticks(lo: float, hi: float, nbins: int) -> np.ndarray:
    """Nice tick locations covering ``[lo, hi]`` with at most ``nbins`` intervals inside.

    The step is the smallest of ``{1, 2, 2.5, 5, 10} x 10^k`` at least ``(hi - lo) / nbins``
    for which at least two ticks fall inside the range; the ticks are its multiples from the
    last at or below ``lo`` to the first at or above ``hi``, so one tick may lie beyond each end
    (the caller keeps those inside the view).  A large common offset (mean above 100 widths) is
    subtracted first, as ``MaxNLocator.tick_values`` does, for precision.

    Parameters
    ----------
    lo, hi : float
        The view (either order; a zero-width view is widened by 1e-13 relative).
    nbins : int
        Maximum number of intervals (>= 1).

    Returns
    -------
    numpy.ndarray
        Increasing tick locations.
    """
    if int(nbins) < 1:
        raise InputError(f"linear_ticks: nbins {nbins!r} (expected an integer >= 1)")
    vmin, vmax = _nonsingular(lo, hi, expander=1e-13, tiny=1e-14)
    scale, offset = _scale_range(vmin, vmax, int(nbins))
    _vmin, _vmax = vmin - offset, vmax - offset
    steps = _STAIRCASE * scale
    raw_step = (_vmax - _vmin) / int(nbins)
    large = np.nonzero(steps >= raw_step)[0]
    istep = int(large[0]) if len(large) else len(steps) - 1
    ticks = np.array([])
    for step in steps[: istep + 1][::-1]:
        best_vmin = (_vmin // step) * step
        tol = _edge_tolerance(step, offset)
        low = _edge_le(_vmin - best_vmin, step, tol)
        high = _edge_ge(_vmax - best_vmin, step, tol)
        ticks = np.arange(low, high + 1) * step + best_vmin
        if ((ticks <= _vmax) & (ticks >= _vmin)).sum() >= 2:
            break
    return ticks + offset


def _log10(values: Iterable[float]) -> np.ndarray:
    return np.log10(np.asarray(values, dtype=float))


def _log10_clipped(values: np.ndarray) -> np.ndarray:
    # LogTransform's 'clip': a non-positive value (a linear fallback tick at 0) maps to -1000.
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.log10(values)
    out[values <= 0] = -1000
    return out


def _exp10(values: np.ndarray) -> np.ndarray:
    # matplotlib's InvertedLogTransform for base 10 (not np.power: the last bit can differ).
    return np.exp(values * np.log(10.0))


def _decades_around(x: float) -> tuple[float, float]:
    """The powers of ten strictly below and strictly above ``x > 0``."""
    less = float(10 ** np.floor(np.log(x) / np.log(10)))
    greater = float(10 ** np.ceil(np.log(x) / np.log(10)))
    return (less / 10 if less == x else less), (greater * 10 if greater == x else greater)


def auto_limits(
    dmin: float, dmax: float, scale: str = "linear", margin: float = 0.05, *, linthresh: float = 1.0
) -> tuple[float, float]:
    """View limits of an axis autoscaled to the data range ``[dmin, dmax]``.

    matplotlib's default (``axes.autolimit_mode`` 'data'): the range is made non-singular, then
    widened by ``margin`` times its width on each side *in the scale's coordinates*
    (``log10 x`` on a log axis, :func:`symlog_transform` on a symlog axis) and mapped back.  A
    zero-width range is widened first: by 5 % of its value on linear and symlog axes (to
    +-0.05 at zero), to the neighbouring decades on a log axis.

    Parameters
    ----------
    dmin, dmax : float
        Smallest and largest data value (finite; on a log axis the smallest *positive* value).
    scale : {"linear", "log", "symlog"}
        Axis scale.
    margin : float
        Fraction of the (transformed) data width added at each end.
    linthresh : float
        Linear threshold of a symlog axis.

    Returns
    -------
    tuple of float
        ``(lo, hi)``, increasing.
    """
    if scale not in _SCALES:
        raise InputError(f"auto_limits: scale {scale!r} is unknown (expected one of {', '.join(_SCALES)})")
    if not (math.isfinite(dmin) and math.isfinite(dmax)):
        raise InputError(f"auto_limits: data range ({dmin!r}, {dmax!r}) (expected finite numbers)")
    if dmin > dmax:
        dmin, dmax = dmax, dmin
    if scale == "log":
        if dmin <= 0:
            raise InputError(f"auto_limits: data minimum {dmin!r} on a log axis (expected a positive number)")
        if dmin == dmax:
            dmin, dmax = _decades_around(dmin)
        t0, t1 = _log10([dmin, dmax])
        delta = (t1 - t0) * margin
        x0, x1 = _exp10(np.array([t0 - delta, t1 + delta]))
        return float(x0), float(x1)
    x0, x1 = _nonsingular(dmin, dmax, expander=0.05)
    if scale == "linear":
        delta = (x1 - x0) * margin
        if not math.isfinite(delta):
            delta = 0.0
        return _nonsingular(x0 - delta, x1 + delta, expander=1e-12, tiny=1e-13)
    t0, t1 = symlog_transform(np.array([x0, x1]), linthresh)
    delta = (t1 - t0) * margin
    y0, y1 = symlog_inverse(np.array([t0 - delta, t1 + delta]), linthresh)
    return _nonsingular(float(y0), float(y1))


def _visible(locs: np.ndarray, lo: float, hi: float) -> np.ndarray:
    vmin, vmax = sorted((lo, hi))
    return locs[(vmin <= locs) & (locs <= vmax)]


def _linear_offset(locs: np.ndarray, lo: float, hi: float) -> float:
    """Additive offset that saves at least four digits on every visible label, else 0."""
    locs = _visible(locs, lo, hi)
    if not len(locs):
        return 0.0
    lmin, lmax = locs.min(), locs.max()
    if lmin == lmax or lmin <= 0 <= lmax:
        return 0.0
    abs_min, abs_max = sorted([abs(float(lmin)), abs(float(lmax))])
    sign = math.copysign(1, lmin)
    # The smallest power of ten at which abs_min and abs_max agree (oom kept as an exponent:
    # 10 ** oom is formed only where it is used, as matplotlib does, to round identically).
    oom_max = np.ceil(math.log10(abs_max))
    oom = 1 + next(o for o in itertools.count(oom_max, -1) if abs_min // 10**o != abs_max // 10**o)
    if (abs_max - abs_min) / 10**oom <= 1e-2:
        # Straddling a multiple of a large power of ten: agree to within one unit instead.
        oom = 1 + next(o for o in itertools.count(oom_max, -1) if abs_max // 10**o - abs_min // 10**o > 1)
    if abs_max // 10**oom >= 10 ** (_OFFSET_THRESHOLD - 1):
        return float(sign * (abs_max // 10**oom) * 10**oom)
    return 0.0


def _order_of_magnitude(locs: np.ndarray, lo: float, hi: float, offset: float) -> int:
    """Exponent factored out of the labels: that of the largest visible tick (of the view width
    when there is an offset) if it is <= -5 or >= 6, else 0."""
    visible = np.abs(_visible(locs, lo, hi))
    if not len(visible):
        return 0
    vmin, vmax = sorted((lo, hi))
    if offset:
        oom = math.floor(math.log10(vmax - vmin))
    else:
        val = visible.max()
        oom = 0 if val == 0 else math.floor(math.log10(val))
    return oom if oom <= _POWER_LIMITS[0] or oom >= _POWER_LIMITS[1] else 0


def _decimals(locs: np.ndarray, lo: float, hi: float, offset: float, oom: int) -> int:
    """Fewest decimals that show every tick (after offset and scaling) to 1e-3 of their range."""
    scaled = (np.asarray([*locs, lo, hi] if len(locs) < 2 else locs) - offset) / 10.0**oom
    loc_range = float(np.ptp(scaled)) or float(np.max(np.abs(scaled))) or 1.0
    if len(locs) < 2:
        scaled = scaled[:-2]
    loc_range_oom = int(math.floor(math.log10(loc_range)))
    sigfigs = max(0, 3 - loc_range_oom)
    thresh = 1e-3 * 10**loc_range_oom
    while sigfigs >= 0:
        if np.abs(scaled - np.round(scaled, decimals=sigfigs)).max() < thresh:
            sigfigs -= 1
        else:
            break
    return sigfigs + 1


def _format_sci(value: float) -> str:
    """``ScalarFormatter.format_data`` without mathtext: ``1e-05`` style as ``1e-5``."""
    e = math.floor(math.log10(abs(value)))
    s = round(value / 10**e, 10)
    significand = ("%d" if s % 1 == 0 else "%1.10g") % s
    return significand if e == 0 else f"{significand}e{e:d}"


def format_linear(locs: Iterable[float], lo: float, hi: float) -> tuple[list[str], str]:
    """Labels of ticks ``locs`` on a linear axis with view ``(lo, hi)``, and its offset text.

    matplotlib's default ``ScalarFormatter``: if the visible ticks share four or more leading
    digits, that common part becomes an additive offset (offset text ``+1.234e3``); if the
    largest visible magnitude (of the view width, with an offset) is ``10^k`` with ``k <= -5``
    or ``k >= 6``, the labels are divided by ``10^k`` (offset text ``1e-5``).  All labels get the
    fewest decimals that distinguish them; minus signs are U+2212.

    Parameters
    ----------
    locs : iterable of float
        Tick locations, as :func:`linear_ticks` returns them (ticks outside the view are
        labelled too, but only visible ones decide offset and exponent).
    lo, hi : float
        The axis view.

    Returns
    -------
    labels : list of str
        One label per tick.
    offset_text : str
        Text at the end of the axis (``""`` when none), e.g. ``"1e−5"`` or ``"1e6+1.5e3"``.
    """
    arr = np.asarray(list(locs), dtype=float)
    if not len(arr):
        return [], ""
    offset = _linear_offset(arr, lo, hi)
    oom = _order_of_magnitude(arr, lo, hi, offset)
    fmt = f"%1.{_decimals(arr, lo, hi, offset, oom)}f"
    labels = []
    for x in arr:
        xp = (x - offset) / (10.0**oom)
        labels.append((fmt % (0 if abs(xp) < 1e-8 else xp)).replace("-", _MINUS))
    offset_text = ""
    if oom or offset:
        sci = f"1e{oom:d}" if oom else ""
        off = ("+" if offset > 0 else "") + _format_sci(offset) if offset else ""
        offset_text = (sci + off).replace("-", _MINUS)
    return labels, offset_text


def _log_stride(n_avail: int, n_request: int, emin: int, emax: int, efmid: float) -> tuple[int, list[int]]:
    """Stride between labelled decades and the decades ticked (one beyond each end)."""
    stride = n_avail // (n_request + 1) + 1
    nr = math.ceil(n_avail / stride)
    if nr <= n_request:
        n_request = nr
    if n_request == 0:  # no decade inside: the two just outside
        return emax + 1 - (emin - 1), [emin - 1, emax + 1]
    if n_request == 1:  # one decade near the centre
        mid = round(efmid)
        stride = max(mid - (emin - 1), (emax + 1) - mid)
        return stride, [mid - stride, mid, mid + stride]
    # The largest stride giving n_request ticks, at multiples of the stride when possible.
    stride = (n_avail - 1) // (n_request - 1)
    if stride < n_avail / n_request:
        stride = n_avail // n_request
    olo = max(n_avail - stride * n_request, 0)
    ohi = min(n_avail - stride * (n_request - 1), stride)
    offset = (-emin) % stride
    if not olo <= offset < ohi:
        offset = olo
    return stride, list(range(emin + offset - stride, emax + stride + 1, stride))


def log_ticks(lo: float, hi: float, numticks: int) -> tuple[np.ndarray, np.ndarray]:
    """Major and minor ticks of a base-10 log axis with view ``(lo, hi)``.

    matplotlib's ``LogLocator`` with ``numticks='auto'``: at most ``numticks`` (clipped to
    ``[2, 9]``, pass :func:`tick_space`) major ticks at decades ``10^k``, every ``stride``-th
    decade when there are more decades than that, plus one tick beyond each end.  Minor ticks
    (``subs='auto'``) lie at ``2..9 x 10^k`` for every decade from the one below the view, but
    only while the view spans fewer than 10 decades and the majors have stride 1.  When that
    would leave at most one tick in the view, the minor ticks are the linear
    :func:`linear_ticks` with 9 bins instead.  Minor ticks on a major tick are removed (as
    ``Axis.get_minorticklocs`` does).

    Parameters
    ----------
    lo, hi : float
        The view (positive, either order).
    numticks : int
        Tick space of the axis.

    Returns
    -------
    major, minor : numpy.ndarray
        Tick locations, increasing; they may extend beyond the view.
    """
    if not (lo > 0 and hi > 0 and math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"log_ticks: view ({lo!r}, {hi!r}) (expected two finite positive numbers)")
    vmin, vmax = sorted((float(lo), float(hi)))
    n_request = int(np.clip(numticks, 2, 9))
    efmin, efmax = _log10([vmin, vmax])
    emin, emax = math.ceil(efmin), math.floor(efmax)
    n_avail = emax - emin + 1
    stride, decades = _log_stride(n_avail, n_request, emin, emax, (efmin + efmax) / 2)
    major = 10.0 ** np.array(decades)
    if n_avail >= 10:
        return major, np.array([])
    subs = np.arange(2.0, 10.0)
    if stride == 1 or n_avail <= 1:
        minor = np.concatenate([subs * 10.0**decade for decade in range(emin - 1, emax + 1)])
    else:
        minor = np.array([])
    if stride == 1 and len(decades) - 2 + ((vmin <= minor) & (minor <= vmax)).sum() <= 1:
        minor = linear_ticks(vmin, vmax, 9)
    if len(minor):
        t_minor, t_major = _log10_clipped(minor), _log10_clipped(major)
        t_lo, t_hi = _log10([vmin, vmax])
        tol = (t_hi - t_lo) * 1e-5
        minor = minor[~np.isclose(t_minor[:, None], t_major[None, :], atol=tol, rtol=0).any(axis=1)]
    return major, minor


def _log_label(x: float) -> str:
    """``LogFormatterSciNotation`` of one base-10 value (major-tick labelling)."""
    if x == 0:
        return r"$\mathdefault{0}$"
    sign = "-" if x < 0 else ""
    x = abs(x)
    fx = math.log(x) / math.log(10.0)
    is_decade = math.isclose(fx, round(fx))
    if is_decade:
        fx = round(fx)
    if abs(fx) < _MIN_EXPONENT:
        return r"$\mathdefault{%s%g}$" % (sign, x)
    if not is_decade:
        exponent = math.floor(fx)
        coeff: float = 10.0 ** (fx - exponent)
        if math.isclose(coeff, round(coeff)):
            coeff = round(coeff)
        return r"$\mathdefault{%s%g\times%s^{%d}}$" % (sign, coeff, "10", exponent)
    return r"$\mathdefault{%s10^{%d}}$" % (sign, fx)


def format_log(locs: Iterable[float]) -> list[str]:
    r"""Mathtext labels of major log-axis ticks, as ``LogFormatterSciNotation`` gives them.

    A decade ``10^k`` becomes ``$\mathdefault{10^{k}}$`` (``1`` is ``10^{0}``), any other value
    ``c x 10^k`` becomes ``$\mathdefault{c\times10^{k}}$``.  The exponent keeps its hyphen-minus:
    mathtext renders it as a minus sign.
    """
    return [_log_label(float(x)) for x in locs]


def format_symlog(locs: Iterable[float]) -> list[str]:
    r"""Mathtext labels of major symlog-axis ticks (``LogFormatterSciNotation``): as
    :func:`format_log` with the sign, and ``0`` as ``$\mathdefault{0}$`` (``-10`` is
    ``$\mathdefault{-10^{1}}$``)."""
    return [_log_label(float(x)) for x in locs]


def symlog_ticks(lo: float, hi: float, linthresh: float) -> np.ndarray:
    """Major ticks of a symlog axis (base 10, linscale 1) with view ``(lo, hi)``.

    matplotlib's ``SymmetricalLogLocator``: ``0`` when the view reaches into the linear band
    ``|x| <= t`` (``t = linthresh``), and ``10^k`` for ``floor(log10 max(t, lo)) <= k <
    ceil(log10(hi + 1))`` (mirrored for the negative side), every ``stride``-th one when there
    would be more than 14 ticks.  A view entirely inside the band gets ``lo, 0, hi``.

    Returns increasing tick locations; they may extend beyond the view ``(lo, hi)``.
    """
    _check_linthresh("symlog_ticks", linthresh)
    vmin, vmax = sorted((float(lo), float(hi)))
    if -linthresh <= vmin < vmax <= linthresh:
        return np.array(sorted({vmin, 0.0, vmax}))
    has_a = vmin < -linthresh
    has_c = vmax > linthresh
    has_b = (has_a and vmax > -linthresh) or (has_c and vmin < linthresh)

    def log_range(a: float, b: float) -> tuple[float, float]:
        return float(np.floor(np.log(a) / np.log(10.0))), float(np.ceil(np.log(b) / np.log(10.0)))

    a_lo, a_hi = log_range(abs(min(-linthresh, vmax)), abs(vmin) + 1) if has_a else (0.0, 0.0)
    c_lo, c_hi = log_range(max(linthresh, vmin), vmax + 1) if has_c else (0.0, 0.0)
    total = (a_hi - a_lo) + (c_hi - c_lo) + (1 if has_b else 0)
    stride = max(total // (15 - 1), 1)
    decades: list[float] = []
    if has_a:
        decades.extend(-1 * (10.0 ** (np.arange(a_lo, a_hi, stride)[::-1])))
    if has_b:
        decades.append(0.0)
    if has_c:
        decades.extend(10.0 ** np.arange(c_lo, c_hi, stride))
    return np.array(decades)


def symlog_transform(x: Iterable[float] | float, linthresh: float) -> np.ndarray:
    r"""matplotlib's symmetric log transform (base 10, linscale 1).

    .. math::

        y = \begin{cases} a x & |x| \le t \\
            \operatorname{sign}(x)\, t \left(a + \log_{10}(|x| / t)\right) & |x| > t \end{cases},
        \qquad a = \frac{1}{1 - 1/10} = \frac{10}{9},

    with ``t = linthresh``: linear inside the band, logarithmic outside, continuous at
    ``+-t`` (a decade outside the band is one unit of ``y`` per ``t``).

    ``x`` is a float or array; the result has its shape.
    """
    _check_linthresh("symlog_transform", linthresh)
    given = np.asarray(x, dtype=float)
    values = np.atleast_1d(given)
    a = 1.0 / (1.0 - 1.0 / 10.0)
    abs_a = np.abs(values)
    inside = abs_a <= linthresh
    if np.all(inside):
        return (values * a).reshape(given.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.sign(values) * linthresh * (a - np.log(linthresh) / np.log(10.0) + np.log(abs_a) / np.log(10.0))
    out[inside] = values[inside] * a
    return out.reshape(given.shape)


def symlog_inverse(y: Iterable[float] | float, linthresh: float) -> np.ndarray:
    r"""Inverse of :func:`symlog_transform` (``InvertedSymmetricalLogTransform``):
    :math:`x = y / a` for :math:`|y| \le a t`, else :math:`\operatorname{sign}(y)\, t\,
    10^{|y|/t - a}`; same shape as ``y``."""
    _check_linthresh("symlog_inverse", linthresh)
    given = np.asarray(y, dtype=float)
    values = np.atleast_1d(given)
    a = 1.0 / (1.0 - 1.0 / 10.0)
    inv_thresh = linthresh * a
    abs_y = np.abs(values)
    inside = abs_y <= inv_thresh
    if np.all(inside):
        return (values / a).reshape(given.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.sign(values) * linthresh * np.exp((abs_y / linthresh - a) * np.log(10.0))
    out[inside] = values[inside] / a
    return out.reshape(given.shape)
