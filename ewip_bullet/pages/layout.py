"""The pieces every results page is made of: a document, sections, sortable tables, figures, videos.

A page is one HTML file with its style and script inline; it fetches nothing from outside its folder.
Figures and videos inside the page's folder are linked by relative paths (the folder travels whole);
a figure elsewhere is inlined as a ``data:`` URI, so that a page never reaches out of its folder.
"""

from __future__ import annotations

import base64
import html
import math
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Sequence

__all__ = ["Cell", "document", "section", "table", "markdown_table", "figure", "figures", "video_grid",
           "definition_list", "write_page", "fmt"]

#: A table cell: its text, or ``(text, sort_key)`` where the key orders the column (``None``: blank, last).
Cell = Any

_STYLE = """
:root { --fg: #1d2330; --muted: #5b6477; --line: #d9dde5; --head: #f3f5f8; --accent: #2456c7; }
* { box-sizing: border-box; }
body { margin: 0; font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: var(--fg); }
header { background: #1d2330; color: #fff; padding: 18px 28px 12px; }
header h1 { margin: 0 0 4px; font-size: 22px; }
header p { margin: 0; color: #c6ccd8; }
nav { margin-top: 10px; display: flex; gap: 18px; flex-wrap: wrap; }
nav a { color: #9ec1ff; text-decoration: none; }
main { max-width: 1340px; margin: 0 auto; padding: 8px 28px 40px; }
section { margin-top: 26px; }
h2 { font-size: 18px; border-bottom: 1px solid var(--line); padding-bottom: 4px; }
h3 { font-size: 15px; margin: 18px 0 6px; }
.note { color: var(--muted); margin: 4px 0 10px; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; font-size: 13.5px; font-variant-numeric: tabular-nums; }
th, td { border: 1px solid var(--line); padding: 4px 8px; text-align: right; white-space: nowrap; }
th:first-child, td:first-child { text-align: left; }
td.text { text-align: left; }
thead th { background: var(--head); position: sticky; top: 0; }
table.sortable thead th { cursor: pointer; user-select: none; }
table.sortable thead th::after { content: " \\2195"; color: #a3aab8; }
table.sortable thead th[aria-sort=ascending]::after { content: " \\2191"; color: var(--accent); }
table.sortable thead th[aria-sort=descending]::after { content: " \\2193"; color: var(--accent); }
tbody tr:nth-child(even) { background: #fafbfc; }
.figures { display: grid; grid-template-columns: repeat(auto-fill, minmax(560px, 1fr)); gap: 18px; }
figure { margin: 0; }
figure img { max-width: 100%; border: 1px solid var(--line); }
figcaption { color: var(--muted); font-size: 13px; }
video { background: #111; max-width: 100%; display: block; }
.videos { display: grid; grid-template-columns: repeat(auto-fill, minmax(300px, 1fr)); gap: 14px; margin-top: 14px; }
.controls { margin: 8px 0; display: flex; gap: 10px; align-items: center; }
button { font: inherit; padding: 3px 12px; border: 1px solid var(--line); background: #fff; border-radius: 4px;
         cursor: pointer; }
dl { display: grid; grid-template-columns: max-content 1fr; gap: 3px 16px; margin: 0; }
dt { color: var(--muted); }
dd { margin: 0; }
pre { background: var(--head); padding: 10px; overflow-x: auto; font-size: 12.5px; }
code { font-size: 13px; }
"""

# Sorting: a click (or Enter) on a header sorts its column, numbers as numbers, blanks last either way.
# Videos: the first video marked data-sync leads; the others follow its play, pause, seek and rate, and
# are nudged back whenever they drift more than 0.1 s from it (a shorter one rests on its last frame).
_SCRIPT = """
"use strict";
function compareCells(a, b, ascending) {
  if (a === "" || b === "") return (a === "") - (b === "");
  const x = Number(a), y = Number(b);
  const d = (isNaN(x) || isNaN(y)) ? (a < b ? -1 : a > b ? 1 : 0) : x - y;
  return ascending ? d : -d;
}
for (const table of document.querySelectorAll("table.sortable")) {
  const heads = [...table.tHead.rows[0].cells];
  heads.forEach((th, col) => {
    th.tabIndex = 0;
    const sort = () => {
      const ascending = th.getAttribute("aria-sort") !== "ascending";
      heads.forEach(h => h.removeAttribute("aria-sort"));
      th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
      const key = row => { const td = row.cells[col]; return td.dataset.sort ?? td.textContent.trim(); };
      const body = table.tBodies[0];
      body.append(...[...body.rows].sort((r, s) => compareCells(key(r), key(s), ascending)));
    };
    th.addEventListener("click", sort);
    th.addEventListener("keydown", e => { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sort(); } });
  });
}
const synced = [...document.querySelectorAll("video[data-sync]")];
if (synced.length) {
  const lead = synced[0], rest = synced.slice(1);
  const at = v => Math.min(lead.currentTime, v.duration || 0);
  const follow = () => {
    for (const v of rest) {
      if (Math.abs(v.currentTime - at(v)) > 0.1) v.currentTime = at(v);
      if (!lead.paused && v.paused && at(v) < v.duration) v.play().catch(() => {});
    }
  };
  lead.addEventListener("play", follow);
  lead.addEventListener("pause", () => { if (!lead.ended) rest.forEach(v => v.pause()); });  // the rest end on their own
  lead.addEventListener("seeked", follow);
  lead.addEventListener("timeupdate", follow);
  lead.addEventListener("ratechange", () => rest.forEach(v => { v.playbackRate = lead.playbackRate; }));
  document.getElementById("play-all")?.addEventListener("click", () => { lead.paused ? lead.play() : lead.pause(); });
  document.getElementById("restart-all")?.addEventListener("click", () => { lead.currentTime = 0; });
}
"""

#: A number at the start of a cell's text, ended by the text's end, a space or % (not a hash's digits).
_NUMBER = re.compile(r"^[−+-]?(\d+(\.\d*)?|\.\d+)([eE][−+-]?\d+)?(?=$|\s|%)")


def fmt(value: Any, spec: str = ".4g") -> Cell:
    """A table cell of a value: its text by ``spec`` (numbers) or ``str``, sorted by the value itself."""
    if value is None or value == "" or (isinstance(value, float) and math.isnan(value)):
        return ("—", None)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    return (format(value, spec), value)


def _sort_key_of(text: str) -> str | None:
    """The number a cell's text starts with (``1.00 [0.9, 1.0]``, ``75%``), ``None`` for a blank, else
    the text itself."""
    text = text.strip()
    if text in ("", "—", "-", "nan"):
        return None
    m = _NUMBER.match(text)
    return m.group(0).replace("−", "-") if m else text


def _cell(cell: Cell) -> str:
    """A ``<td>``: a number's cell carries its sort key (``data-sort``; empty for a blank), a text's is left-aligned."""
    text, key = cell if isinstance(cell, tuple) else (str(cell), _sort_key_of(str(cell)))
    key = "" if key is None else str(key)
    numeric = _NUMBER.match(key) is not None
    attrs = f' data-sort="{html.escape(key)}"' if numeric or key == "" else ' class="text"'
    return f"<td{attrs}>{html.escape(str(text))}</td>"


def table(headers: Sequence[str], rows: Sequence[Sequence[Cell]], sortable: bool = True) -> str:
    """An HTML table; sortable by any column when ``sortable``. Headers carry the units (``RMS x error [m]``)."""
    for i, row in enumerate(rows):
        if len(row) != len(headers):
            raise ValueError(f"table row {i + 1} has {len(row)} cells for {len(headers)} columns")
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "\n".join("<tr>" + "".join(_cell(c) for c in row) + "</tr>" for row in rows)
    cls = ' class="sortable"' if sortable else ""
    return f'<div class="scroll"><table{cls}><thead><tr>{head}</tr></thead>\n<tbody>\n{body}\n</tbody></table></div>'


def markdown_table(text: str, source: str = "table") -> tuple[list[str], list[list[str]]]:
    """``(headers, rows)`` of the pipe table the project writes (``metrics.md``): ``| a | b |`` lines,
    the second a ``|---|`` rule; ``\\|`` is a literal bar."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    if len(lines) < 2 or not lines[0].startswith("|") or not set(lines[1]) <= set("|-: "):
        raise ValueError(f"{source}: not a Markdown pipe table (a header line, then a |---| rule)")

    def cells(line: str) -> list[str]:
        inner = line[1:-1] if line.endswith("|") and not line.endswith("\\|") else line[1:]
        return [p.strip().replace("\\|", "|") for p in re.split(r"(?<!\\)\|", inner)]

    headers = cells(lines[0])
    rows = [cells(ln) for ln in lines[2:]]
    for n, row in enumerate(rows, start=3):
        if len(row) != len(headers):
            raise ValueError(f"{source}: line {n} has {len(row)} cells for {len(headers)} columns")
    return headers, rows


def figure(path: Path, page_dir: Path, caption: str | None = None) -> str:
    """An ``<img>`` of a PNG: linked relative to the page when inside its folder, else inlined."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"figure {path} not found")
    try:
        src = path.resolve().relative_to(Path(page_dir).resolve()).as_posix()
    except ValueError:
        src = "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode()
    caption = caption or path.name
    return (f'<figure><img src="{html.escape(src)}" alt="{html.escape(caption)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def figures(paths: Sequence[Path], page_dir: Path) -> str:
    return '<div class="figures">' + "\n".join(figure(p, page_dir) for p in paths) + "</div>"


def video_grid(lead: tuple[str, str] | None, others: Sequence[tuple[str, str]]) -> str:
    """Videos playing in step: ``lead`` (label, relative src; shown first and large) drives the ``others``."""
    def one(label: str, src: str, attrs: str = "") -> str:
        return (f'<figure><video data-sync muted playsinline preload="metadata" src="{html.escape(src)}"{attrs}>'
                f"</video><figcaption>{html.escape(label)}</figcaption></figure>")

    if lead is None:
        if not others:
            return ""
        lead, others = others[0], others[1:]
    buttons = ('<div class="controls"><button id="play-all" type="button">play / pause all</button>'
               '<button id="restart-all" type="button">restart</button>'
               '<span class="note">the first video\'s controls drive them all</span></div>')
    grid = '<div class="videos">' + "\n".join(one(label, src, " controls") for label, src in others) + "</div>"
    return buttons + one(*lead, " controls") + (grid if others else "")


def definition_list(items: Sequence[tuple[str, str]]) -> str:
    return "<dl>" + "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in items) + "</dl>"


def section(anchor: str, heading: str, body: str, note: str | None = None) -> tuple[str, str, str]:
    """A page section: its anchor, heading and HTML body (under an optional note)."""
    note_html = f'<p class="note">{html.escape(note)}</p>' if note else ""
    return anchor, heading, note_html + body


def document(title: str, subtitle: str, sections: Sequence[tuple[str, str, str]]) -> str:
    """The whole page: a header with the title, a line under it and links to each section."""
    nav = "".join(f'<a href="#{a}">{html.escape(h)}</a>' for a, h, _ in sections)
    body = "\n".join(f'<section id="{a}"><h2>{html.escape(h)}</h2>\n{b}\n</section>' for a, h, b in sections)
    return (f'<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head>\n<body>\n"
            f"<header><h1>{html.escape(title)}</h1><p>{html.escape(subtitle)}</p><nav>{nav}</nav></header>\n"
            f"<main>\n{body}\n</main>\n<script>{_SCRIPT}</script>\n</body></html>\n")


def write_page(path: Path, text: str) -> Path:
    """Write the page whole or not at all (a temporary file renamed over ``path``)."""
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise ValueError(f"a page's path must end in .html, got {path}")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"cannot write the page {path}: its folder {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
