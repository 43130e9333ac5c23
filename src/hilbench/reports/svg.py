"""Small server-side SVG charts: line/step time series and a colour scale.

Why SVG generated here rather than a plotting library: the report must work offline as one
file, and inline SVG needs no script at all, so it renders the same in any browser, in a CI
artefact viewer and in a headless test, and it cannot fail to load. The charts are simple
(a few series against time), which a hundred lines draw well.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from html import escape
from operator import itemgetter

import numpy as np

#: Viridis at 9 stops: perceptually even and readable when printed grey.
_VIRIDIS = ((68, 1, 84), (71, 44, 122), (59, 81, 139), (44, 113, 142), (33, 144, 141),
            (39, 173, 129), (92, 200, 99), (170, 220, 50), (253, 231, 37))
_VIRIDIS_RGB = np.array(_VIRIDIS, dtype=np.int64)


def colour(u: float) -> str:
    """The viridis colour at u in [0, 1] (clamped) as #rrggbb."""
    return colours([u])[0]


def colours(us: Sequence[float]) -> list[str]:
    """colour(u) of each of `us`, all at once (a trajectory colours every sample)."""
    u = np.asarray(us, dtype=float)
    u = np.where(np.isfinite(u), np.clip(u, 0.0, 1.0), 0.0)
    pos = u * (len(_VIRIDIS) - 1)
    i = np.minimum(pos.astype(np.int64), len(_VIRIDIS) - 2)
    f = pos - i
    a, b = _VIRIDIS_RGB[i], _VIRIDIS_RGB[i + 1]
    # The same arithmetic, term by term, as the scalar formula a + f * (b - a), rounded
    # half to even as Python's round() is: the same colours to the bit.
    rgb = np.rint(a + f[:, None] * (b - a)).astype(np.int64)
    codes = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    names: dict[int, str] = {}
    return [names.get(c) or names.setdefault(c, f"#{c:06x}") for c in codes.tolist()]


def nice_ticks(lo: float, hi: float, count: int = 6) -> list[float]:
    """Round tick values covering [lo, hi] (steps of 1, 2 or 5 times a power of ten)."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(count - 1, 1)
    mag = 10 ** math.floor(math.log10(raw))
    # The round step nearest the raw one (by ratio), so the count stays close to `count`.
    step = min((m * mag for m in (1, 2, 5, 10)), key=lambda st: abs(math.log(st / raw)))
    first = math.ceil(lo / step - 1e-9) * step
    ticks = []
    v = first
    while v <= hi + 1e-9 * step:
        ticks.append(round(v, 10))
        v += step
    return ticks


def fmt(v: float) -> str:
    """A tick label without trailing zeros."""
    return f"{v:.6g}"


@dataclass
class Series:
    """One line on a chart: points (t, value); None values break the line."""

    label: str
    points: Sequence[tuple[float, float | None]]
    colour: str
    step: bool = False  # hold each value until the next sample (flags, commands)
    dash: str = ""
    width: float = 1.5


def decimate(points: Sequence[tuple[float, float | None]],
             max_points: int = 1500) -> list[tuple[float, float | None]]:
    """At most about `max_points` points, keeping each bucket's extremes so spikes survive.

    The buckets' extremes are found with numpy; the points kept are the same (the same
    objects, in the same order) as decimate_loop keeps, which says what they are.
    """
    n = len(points)
    if n <= max_points:
        return list(points)
    buckets = max_points // 2
    size = n / buckets
    # Bucket b is points[int(b * size):int((b + 1) * size)], computed as decimate_loop does.
    starts = [int(b * size) for b in range(buckets)]
    end = int(buckets * size)
    values = list(map(itemgetter(1), points[:end]))
    v = np.array(values, dtype=float)  # None becomes NaN
    gap = np.isnan(v)
    if int(gap.sum()) != values.count(None):
        # A NaN value: min() and max() keep whichever came first; the loop does the same.
        return decimate_loop(points, max_points)
    lo = _first_extreme(np.where(gap, np.inf, v), gap, starts, np.minimum)
    hi = _first_extreme(np.where(gap, -np.inf, v), gap, starts, np.maximum)
    gaps = np.logical_or.reduceat(gap, starts).tolist()
    empty = np.logical_and.reduceat(gap, starts).tolist()  # no value in the bucket
    out: list[tuple[float, float | None]] = []
    for b, start in enumerate(starts):
        if gaps[b]:  # a gap inside: keep it as a gap
            out.append((points[start][0], None))
        if empty[b]:
            continue
        least, most = points[lo[b]], points[hi[b]]
        if least == most:
            out.append(least)
        elif least[0] < most[0]:
            out += (least, most)
        elif most[0] < least[0]:
            out += (most, least)
        else:  # at the same time: in the order decimate_loop's set gives them
            out.extend(sorted({least, most}, key=_time))
    return out


def _time(p: tuple[float, float | None]) -> float:
    return p[0]


def _first_extreme(v: np.ndarray, gap: np.ndarray, starts: list[int], ufunc: np.ufunc
                   ) -> list[int]:
    """Per bucket (from each of `starts` to the next), the index of the first value that is
    the bucket's least (ufunc np.minimum) or greatest (np.maximum), as min() and max() pick."""
    extreme = ufunc.reduceat(v, starts)
    lengths = np.diff(np.append(starts, len(v)))
    hit = (v == np.repeat(extreme, lengths)) & ~gap
    index = np.where(hit, np.arange(len(v)), len(v))
    return np.minimum.reduceat(index, starts).tolist()


def decimate_loop(points: Sequence[tuple[float, float | None]],
                  max_points: int = 1500) -> list[tuple[float, float | None]]:
    """decimate() one bucket at a time in plain Python: what it keeps, said simply."""
    n = len(points)
    if n <= max_points:
        return list(points)
    buckets = max_points // 2
    size = n / buckets
    out: list[tuple[float, float | None]] = []
    for b in range(buckets):
        chunk = points[int(b * size):int((b + 1) * size)]
        if not chunk:
            continue
        vals = [p for p in chunk if p[1] is not None]
        if len(vals) < len(chunk):  # a gap inside: keep it as a gap
            out.append((chunk[0][0], None))
        if vals:
            lo = min(vals, key=lambda p: p[1])
            hi = max(vals, key=lambda p: p[1])
            out.extend(sorted({lo, hi}, key=lambda p: p[0]))
    return out


def line_chart(title: str, series: Sequence[Series], *, y_label: str, x_label: str = "t [s]",
               width: int = 900, height: int = 220, y_range: tuple[float, float] | None = None,
               x_range: tuple[float, float] | None = None, chart_id: str = "",
               y_ticks: Sequence[tuple[float, str]] | None = None) -> str:
    """An SVG line chart of `series` against time, with axes, ticks and a legend.

    `y_ticks` replaces the numeric y ticks with labelled ones (value, label).
    """
    left, right, top, bottom = 60, 150, 24, 36
    pw, ph = width - left - right, height - top - bottom
    if x_range is not None:
        x0, x1 = x_range
    else:
        xs = [p[0] for s in series for p in s.points]
        x0, x1 = (min(xs), max(xs)) if xs else (0.0, 1.0)
    if x1 <= x0:
        x1 = x0 + 1.0
    if y_range is not None:
        y0, y1 = y_range
    else:
        ys = [p[1] for s in series for p in s.points if p[1] is not None]
        y0, y1 = (min(ys), max(ys)) if ys else (0.0, 1.0)
        pad = 0.05 * (y1 - y0) if y1 > y0 else 0.5
        y0, y1 = y0 - pad, y1 + pad

    def px(t: float) -> float:
        return left + (t - x0) / (x1 - x0) * pw

    def py(v: float) -> float:
        return top + (y1 - min(max(v, y0), y1)) / (y1 - y0) * ph

    def py_each(v: np.ndarray) -> np.ndarray:  # py of every value, the same to the bit
        return top + (y1 - np.minimum(np.maximum(v, y0), y1)) / (y1 - y0) * ph

    parts = [f'<svg class="chart" id="{escape(chart_id)}" xmlns="http://www.w3.org/2000/svg" '
             f'width="{width}" height="{height}" viewBox="0 0 {width} {height}" role="img" '
             f'aria-label="{escape(title)}">',
             f'<text x="{left}" y="15" class="title">{escape(title)}</text>',
             f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" class="plot"/>']
    ticks = y_ticks if y_ticks is not None else [(v, fmt(v)) for v in nice_ticks(y0, y1, 5)]
    for v, label in ticks:
        y = py(v)
        parts.append(f'<line x1="{left}" x2="{left + pw}" y1="{y:.1f}" y2="{y:.1f}" '
                     f'class="grid"/><text x="{left - 6}" y="{y + 4:.1f}" class="ytick">'
                     f'{escape(label)}</text>')
    for t in nice_ticks(x0, x1, 10):
        x = px(t)
        parts.append(f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{top}" y2="{top + ph}" class="grid"/>'
                     f'<text x="{x:.1f}" y="{top + ph + 14}" class="xtick">{fmt(t)}</text>')
    parts.append(f'<text x="{left + pw / 2}" y="{height - 4}" class="xlabel">'
                 f'{escape(x_label)}</text>')
    parts.append(f'<text transform="translate(14 {top + ph / 2}) rotate(-90)" '
                 f'class="ylabel">{escape(y_label)}</text>')
    for k, s in enumerate(series):
        d = _path(decimate(s.points), px, py_each, s.step)
        dash = f' stroke-dasharray="{s.dash}"' if s.dash else ""
        if d:
            parts.append(f'<path d="{d}" fill="none" stroke="{s.colour}" '
                         f'stroke-width="{s.width}"{dash} class="series">'
                         f'<title>{escape(s.label)}</title></path>')
        ly = top + 12 + 16 * k
        lx = left + pw + 12
        parts.append(f'<line x1="{lx}" x2="{lx + 22}" y1="{ly}" y2="{ly}" stroke="{s.colour}" '
                     f'stroke-width="2.5"{dash}/><text x="{lx + 28}" y="{ly + 4}" '
                     f'class="legend">{escape(s.label)}</text>')
    parts.append("</svg>")
    return "".join(parts)


def _path(points: Sequence[tuple[float, float | None]],
          px: Callable[[np.ndarray], np.ndarray], py: Callable[[np.ndarray], np.ndarray],
          step: bool) -> str:
    """SVG path data through `points` (a None value lifts the pen); px and py map arrays
    of times and values to pixels."""
    if not points:
        return ""
    values = [p[1] for p in points]
    xs = px(np.array([p[0] for p in points], dtype=float)).tolist()
    ys = py(np.array(values, dtype=float)).tolist()  # (None: NaN, not drawn)
    cmds: list[str] = []
    pen_up = True
    for x, y, v in zip(xs, ys, values, strict=True):
        if v is None:
            pen_up = True
        elif pen_up:
            cmds.append(f"M{x:.1f},{y:.1f}")
            pen_up = False
        elif step:
            cmds.append(f"H{x:.1f}V{y:.1f}")
        else:
            cmds.append(f"L{x:.1f},{y:.1f}")
    return "".join(cmds)


def colour_bar(x: float, y: float, height: float, lo: float, hi: float, label: str) -> str:
    """A vertical viridis colour bar from `lo` (bottom) to `hi` (top) as SVG elements."""
    stops = "".join(f'<stop offset="{k / 8:.3f}" stop-color="{colour(1 - k / 8)}"/>'
                    for k in range(9))
    parts = [f'<defs><linearGradient id="vbar" x1="0" y1="0" x2="0" y2="1">{stops}'
             f'</linearGradient></defs>',
             f'<rect x="{x}" y="{y}" width="14" height="{height}" fill="url(#vbar)" '
             f'class="colourbar"/>']
    for v in nice_ticks(lo, hi, 6):
        ty = y + (hi - v) / (hi - lo) * height
        parts.append(f'<line x1="{x + 14}" x2="{x + 18}" y1="{ty:.1f}" y2="{ty:.1f}" '
                     f'stroke="#333"/><text x="{x + 21}" y="{ty + 4:.1f}" class="legend">'
                     f'{fmt(v)}</text>')
    parts.append(f'<text transform="translate({x + 56} {y + height / 2}) rotate(-90)" '
                 f'class="ylabel">{escape(label)}</text>')
    return "".join(parts)


def star(cx: float, cy: float, r: float, fill: str, label: str) -> str:
    """A five-pointed star (the paper's start and goal markers)."""
    pts = []
    for k in range(10):
        a = -math.pi / 2 + k * math.pi / 5
        rr = r if k % 2 == 0 else r * 0.45
        pts.append(f"{cx + rr * math.cos(a):.1f},{cy + rr * math.sin(a):.1f}")
    return (f'<polygon points="{" ".join(pts)}" fill="{fill}" stroke="#333" stroke-width="0.8">'
            f'<title>{escape(label)}</title></polygon>')
