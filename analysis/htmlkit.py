"""Small pieces of HTML for the report (:mod:`analysis.report`): escaping, numbers, tables and
embedded figures, and the page's style."""

from __future__ import annotations

import base64
import html
from pathlib import Path

import numpy as np
import pandas as pd

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; max-width: 1080px;
       margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { margin-bottom: 0.2em; } h2 { border-bottom: 2px solid #1b6ca8; padding-bottom: 0.2em;
       margin-top: 2em; } h3 { margin-top: 1.6em; }
table { border-collapse: collapse; font-size: 0.88em; }
div.table { overflow-x: auto; margin: 0.6em 0 1em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: right; vertical-align: top; }
th { background: #eef3f8; } td.text, th.text { text-align: left; }
.banner { background: #fff3cd; border: 2px solid #e0a800; padding: 0.8em 1em; font-weight: 600; }
.bad { color: #a4161a; font-weight: 600; } .muted { color: #666; font-size: 0.9em; }
img { max-width: 100%; height: auto; border: 1px solid #ddd; margin: 0.4em 0; }
figure { margin: 0.4em 0 1em; } figure img { display: block; margin: 0; }
figcaption { color: #555; font-size: 0.88em; margin-top: 0.3em; }
.walkers img { background: black; } .walkers figcaption { max-width: 36em; }
.pair { display: flex; gap: 1em; align-items: flex-start; }
.pair figure { flex: 0 1 auto; min-width: 0; margin: 0.4em 0; }
@media (max-width: 900px) { .pair { flex-wrap: wrap; } }
code { background: #f4f4f4; padding: 0 0.2em; }
"""
"""Figures keep their aspect ratio at any width: images are only ever scaled down, uniformly
(``max-width`` with ``height: auto``), and the two figures of a ``.pair`` sit in flex items that
shrink together (never stretched to the row's height, ``align-items: flex-start``); below 900 px they
wrap onto two lines."""


def count(n: int, what: str) -> str:
    """``1 walker``, ``2 walkers`` (``1 axis``, ``2 axes``)."""
    plural = what[:-2] + "es" if what.endswith("is") else what + "s"
    return f"{n} {what if n == 1 else plural}"


def e(value) -> str:
    """HTML-escaped text of a value."""
    return html.escape(str(value))


def num(value, digits: int = 3) -> str:
    """A number with ``digits`` decimals (whole numbers as they are); ``–`` for none or NaN."""
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "–"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return f"{value:.{digits}f}"


def p_value(value) -> str:
    """A p-value with 4 decimals, or in exponent notation below 0.0001; ``–`` for none."""
    if value is None or not np.isfinite(value):
        return "–"
    return f"{value:.4f}" if value >= 0.0001 else f"{value:.1e}"


def _is_number(value) -> bool:
    text = str(value).replace("≤ ", "").split(" ")[0].rstrip("%°")
    try:
        float(text.replace("–", "nan"))
    except ValueError:
        return False
    return True


def table(header: list[str], rows: list[list]) -> str:
    """An HTML table; columns whose cells are all numbers are right-aligned, others left."""
    numeric = [all(_is_number(r[i]) for r in rows) if rows else False for i in range(len(header))]

    def cell(tag: str, i: int, v) -> str:
        return f"<{tag}{'' if numeric[i] else ' class=text'}>{v}</{tag}>"

    head = "".join(cell("th", i, e(h)) for i, h in enumerate(header))
    body = "".join("<tr>" + "".join(cell("td", i, v) for i, v in enumerate(r)) + "</tr>"
                   for r in rows)
    return f'<div class="table"><table><tr>{head}</tr>{body}</table></div>'


SCREEN_DPI = 100
"""Pixels an inch a figure is shown at: a PNG recorded at more (the figures' 200) is shown at that
fraction of its pixel width, the size it had at 100 dpi, and stays sharp on a high-density screen."""


def png_width(content: bytes) -> int | None:
    """The width to show a PNG at, in CSS pixels, when it records more than :data:`SCREEN_DPI`
    pixels an inch (its pHYs chunk, in pixels a metre); None otherwise (shown at its own size)."""
    if content[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    width = int.from_bytes(content[16:20], "big")
    offset = 8
    while offset + 8 <= len(content):
        length = int.from_bytes(content[offset:offset + 4], "big")
        kind = content[offset + 4:offset + 8]
        if kind == b"pHYs" and length == 9:
            body = content[offset + 8:offset + 17]
            per_metre, unit = int.from_bytes(body[:4], "big"), body[8]
            dpi = per_metre * 0.0254
            return round(width * SCREEN_DPI / dpi) if unit == 1 and dpi > SCREEN_DPI + 1 else None
        if kind in (b"IDAT", b"IEND"):
            return None
        offset += 12 + length
    return None


def image(path: Path | None, alt: str, css: str = "") -> str:
    """An ``<img>`` with the file embedded as a data URI ('' without a file); a PNG of more than
    :data:`SCREEN_DPI` is given the width it has at that (:func:`png_width`)."""
    if path is None:
        return ""
    kind = "gif" if path.suffix == ".gif" else "png"
    content = path.read_bytes()
    data = base64.b64encode(content).decode("ascii")
    extra = f' class="{css}"' if css else ""
    width = png_width(content) if kind == "png" else None
    if width is not None:
        extra += f' width="{width}"'
    return f'<img{extra} alt="{e(alt)}" src="data:image/{kind};base64,{data}">'


def figure(path: Path | None, alt: str, caption: str = "", css: str = "") -> str:
    """An embedded image in a ``<figure>``, with a caption if given ('' without an image)."""
    if path is None:
        return ""
    extra = f' class="{css}"' if css else ""
    text = f"<figcaption>{caption}</figcaption>" if caption else ""
    return f"<figure{extra}>{image(path, alt)}{text}</figure>"


def ci(row: pd.Series, name: str) -> str:
    """A table cell: ``row[name]`` with its ``_low`` … ``_high`` interval beside it."""
    return (f"{num(row[name])} <span class=muted>[{num(row[name + '_low'], 2)}, "
            f"{num(row[name + '_high'], 2)}]</span>")


