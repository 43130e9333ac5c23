"""Small server-side SVG charts: line/step time series and a colour scale.

Why SVG generated here rather than a plotting library: the report must work offline as one
file, and inline SVG needs no script at all, so it renders the same in any browser, in a CI
artefact viewer and in a headless test, and it cannot fail to load. The charts are simple
(a few series against time), which a hundred lines draw well.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from html import escape

#: Viridis at 9 stops: perceptually even and readable when printed grey.
_VIRIDIS = ((68, 1, 84), (71, 44, 122), (59, 81, 139), (44, 113, 142), (33, 144, 141),
            (39, 173, 129), (92, 200, 99), (170, 220, 50), (253, 231, 37))


def colour(u: float) -> str:
    """The viridis colour at u in [0, 1] (clamped) as #rrggbb."""
    u = 0.0 if not math.isfinite(u) else min(1.0, max(0.0, u))
    pos = u * (len(_VIRIDIS) - 1)
    i = min(int(pos), len(_VIRIDIS) - 2)
    f = pos - i
    a, b = _VIRIDIS[i], _VIRIDIS[i + 1]
    r, g, bl = (round(a[k] + f * (b[k] - a[k])) for k in range(3))
    return f"#{r:02x}{g:02x}{bl:02x}"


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
    """At most about `max_points` points, keeping each bucket's extremes so spikes survive."""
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
    xs = [p[0] for s in series for p in s.points]
    ys = [p[1] for s in series for p in s.points if p[1] is not None]
    x0, x1 = x_range or ((min(xs), max(xs)) if xs else (0.0, 1.0))
    if x1 <= x0:
        x1 = x0 + 1.0
    if y_range is not None:
        y0, y1 = y_range
    else:
        y0, y1 = (min(ys), max(ys)) if ys else (0.0, 1.0)
        pad = 0.05 * (y1 - y0) if y1 > y0 else 0.5
        y0, y1 = y0 - pad, y1 + pad

    def px(t: float) -> float:
        return left + (t - x0) / (x1 - x0) * pw

    def py(v: float) -> float:
        return top + (y1 - min(max(v, y0), y1)) / (y1 - y0) * ph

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
        d = _path(decimate(s.points), px, py, s.step)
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


def _path(points: Sequence[tuple[float, float | None]], px, py, step: bool) -> str:
    cmds: list[str] = []
    pen_up = True
    last_y: float | None = None
    for t, v in points:
        if v is None:
            pen_up = True
            continue
        x, y = px(t), py(v)
        if pen_up:
            cmds.append(f"M{x:.1f},{y:.1f}")
            pen_up = False
        else:
            if step and last_y is not None:
                cmds.append(f"H{x:.1f}")
            cmds.append(f"L{x:.1f},{y:.1f}" if not step else f"V{y:.1f}")
        last_y = y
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
