"""A small HTML page builder for reports: self-contained, offline, no scripts.

Figures are PNG files beside the page, linked by relative paths, so the folder can be zipped,
mailed or served as it is; the page uses no external resources (fonts, scripts, styles).
"""

from __future__ import annotations

import html
import os
from pathlib import Path

__all__ = ["Page"]

_STYLE = (
    "body{font-family:system-ui,sans-serif;max-width:72em;margin:2em auto;padding:0 1em;color:#222}"
    "table{border-collapse:collapse;margin:.8em 0}td,th{border:1px solid #ccc;padding:.25em .6em;text-align:right}"
    "th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}"
    "figure{display:inline-block;margin:.4em;vertical-align:top;max-width:100%}"
    "figure img{max-width:100%;height:auto;border:1px solid #ddd}figcaption{font-size:.85em;color:#555;max-width:40em}"
    "nav a{margin-right:1em}.note{color:#555;font-size:.9em}"
)


class Page:
    """Accumulates sections of a report and renders them as one HTML document."""

    def __init__(self, title: str, folder):
        self.title = title
        self.folder = Path(folder)
        self._parts: list[str] = []
        self._toc: list[tuple[str, str]] = []
        self._n_headings = 0

    def heading(self, text: str, level: int = 2) -> "Page":
        """A section heading; level 2 headings are listed in the page's navigation bar."""
        self._n_headings += 1  # every heading its own anchor (sub-headings too), so no id repeats
        anchor = f"s{self._n_headings}"
        if level == 2:
            self._toc.append((anchor, text))
        self._parts.append(f"<h{level} id='{anchor}'>{html.escape(text)}</h{level}>")
        return self

    def paragraph(self, text: str, note: bool = False) -> "Page":
        cls = " class='note'" if note else ""
        self._parts.append(f"<p{cls}>{html.escape(text)}</p>")
        return self

    def table(self, rows, header) -> "Page":
        head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
        self._parts.append(f"<table><tr>{head}</tr>{body}</table>")
        return self

    def figures(self, items) -> "Page":
        """``items``: (path, caption) pairs; paths must lie inside the report folder."""
        out = []
        for path, caption in items:
            if path is None:  # a figure that was not drawn
                continue
            rel = os.path.relpath(Path(path), self.folder)
            if rel.startswith(".."):
                raise ValueError(f"figure {path} is outside the report folder {self.folder}")
            src = html.escape(Path(rel).as_posix(), quote=True)
            out.append(f"<figure><img src='{src}' alt='{html.escape(caption, quote=True)}'>"
                       f"<figcaption>{html.escape(caption)}</figcaption></figure>")
        if out:
            self._parts.append("<div>" + "".join(out) + "</div>")
        return self

    def render(self) -> str:
        toc = " ".join(f"<a href='#{a}'>{html.escape(t)}</a>" for a, t in self._toc)
        return (
            "<!doctype html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<title>{html.escape(self.title)}</title><style>{_STYLE}</style></head><body>\n"
            f"<h1>{html.escape(self.title)}</h1>\n<nav>{toc}</nav>\n" + "\n".join(self._parts) + "\n</body></html>\n"
        )
