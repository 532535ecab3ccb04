"""A :class:`~auv_mujoco.sinks.report_model.Report` as one self-contained HTML page.

Everything the page shows is in the file: the CSS in a ``<style>`` element, the figures as ``data:image/png;base64``
URIs, no script, no font, no link to another file or site, so the page opens the same offline, from a CI
artifact or an e-mail. Every text read from a file is HTML-escaped. Tables carry what a program reading the page
needs: a row's ``data-key`` (the law, the check, the run id) and ``class`` (``pass`` or ``fail``), a value
cell's ``data-key`` (the metrics.json key) and ``data-value`` (the value as JSON, exactly as read).
"""

from __future__ import annotations

import base64
import struct
from html import escape

from auv_mujoco.sinks.report_model import Figure, Report, Section, Table

__all__ = ["render"]

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;margin:0;color:#1b1f24;
background:#fff;line-height:1.4}
main{max-width:1280px;margin:0 auto;padding:16px 24px 48px}
h1{font-size:1.5em;margin:.3em 0}h2{font-size:1.25em;margin:1.4em 0 .4em;border-bottom:1px solid #d0d7de}
h3{font-size:1.05em;margin:1.1em 0 .3em}
.verdict{display:inline-block;padding:4px 12px;border-radius:6px;font-weight:600}
.verdict.ok{background:#dafbe1;color:#116329}.verdict.bad{background:#ffebe9;color:#a40e26}
.note{background:#fff8c5;border:1px solid #d4a72c;border-radius:6px;padding:6px 10px;margin:6px 0}
.wrap{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;margin:4px 0 10px;font-size:.9em}
th,td{border:1px solid #d0d7de;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#f6f8fa}td.num{text-align:right;font-variant-numeric:tabular-nums}
tr.pass td{background:#f0fff4}tr.fail td{background:#fff0f0}
td.result{font-weight:700}tr.pass td.result{color:#116329}tr.fail td.result{color:#a40e26}
dl.facts{display:grid;grid-template-columns:max-content 1fr;gap:2px 14px;margin:6px 0}
dl.facts dt{font-weight:600}dl.facts dd{margin:0}
pre{background:#f6f8fa;border:1px solid #d0d7de;border-radius:6px;padding:8px;overflow-x:auto;font-size:.85em}
figure{margin:12px 0}figure img{max-width:min(100%,1100px);height:auto;border:1px solid #d0d7de}
figcaption{font-size:.9em;color:#57606a}
details{margin:8px 0}summary{cursor:pointer;padding:2px 0}
nav a{margin-right:12px}
footer{margin-top:24px;font-size:.8em;color:#57606a}
"""


def _png_size(png: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR chunk, or None for data that is not a PNG."""
    if len(png) < 24 or not png.startswith(b"\x89PNG\r\n\x1a\n") or png[12:16] != b"IHDR":
        return None
    return struct.unpack(">II", png[16:24])


def _attrs(**kw: str | None) -> str:
    return "".join(f' {k.rstrip("_").replace("_", "-")}="{escape(v, quote=True)}"' for k, v in kw.items() if v is not None)


def _is_number(raw: str | None) -> bool:
    if raw is None or raw in ("true", "false", "null"):
        return False
    try:
        float(raw)
    except ValueError:
        return False
    return True


OPEN_ROWS = 60
"""A table of more rows is folded (a <details> element, opened with a click; no script)."""
OPEN_LINES = 80
"""A text of more lines (the swarm's scenario.toml: 5000) is folded likewise."""


def _folded(title: str, body: str, *, is_open: bool, size: str) -> str:
    return (f"<details{' open' if is_open else ''}><summary><strong>{escape(title)}</strong> ({escape(size)})"
            f"</summary>{body}</details>")


def _table(t: Table) -> str:
    body = _table_body(t)
    if len(t.rows) > OPEN_ROWS:
        return _folded(t.title, body, is_open=False, size=t.note or f"{len(t.rows)} rows")
    return f"<h3>{escape(t.title)}</h3>{body}"


def _table_body(t: Table) -> str:
    out = []
    if t.note:
        out.append(f'<p class="note">{escape(t.note)}</p>')
    out.append(f'<div class="wrap"><table{_attrs(data_table=t.kind or None)}><thead><tr>')
    out.extend(f"<th>{escape(h)}</th>" for h in t.header)
    out.append("</tr></thead><tbody>")
    for i, row in enumerate(t.rows):
        key = t.row_keys[i] if i < len(t.row_keys) and t.row_keys[i] else None
        mark = t.row_marks[i] if i < len(t.row_marks) and t.row_marks[i] else None
        out.append(f"<tr{_attrs(class_=mark, data_key=key)}>")
        for j, c in enumerate(row):
            cls = "num" if _is_number(c.raw) else None
            if t.header[j:j + 1] == ("result",):
                cls = "result"
            out.append(f"<td{_attrs(class_=cls, data_key=c.key, data_value=c.raw)}>{escape(c.text)}</td>")
        out.append("</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def _figure(f: Figure) -> str:
    size = _png_size(f.png)
    dims = f' width="{size[0]}" height="{size[1]}"' if size else ""
    uri = "data:image/png;base64," + base64.b64encode(f.png).decode("ascii")
    return (f'<figure><img src="{uri}" alt="{escape(f.title, quote=True)}"{dims}>'
            f"<figcaption>{escape(f.title)} ({escape(f.source)})</figcaption></figure>")


def _section(s: Section) -> str:
    out = [f"<section{_attrs(id=s.anchor or None)}><h2>{escape(s.title)}</h2>"]
    out.extend(f'<p class="note">{escape(n)}</p>' for n in s.notes)
    if s.facts:
        out.append('<dl class="facts">')
        out.extend(f"<dt>{escape(k)}</dt><dd>{escape(v)}</dd>" for k, v in s.facts if v)
        out.append("</dl>")
    out.extend(_table(t) for t in s.tables)
    if s.figures:
        out.append("<h3>Figures</h3>")
        out.extend(_figure(f) for f in s.figures)
    for title, text in s.texts:
        n = len(text.splitlines())
        out.append(_folded(title, f"<pre>{escape(text)}</pre>", is_open=n <= OPEN_LINES, size=f"{n} lines"))
    out.append("</section>")
    return "".join(out)


def render(report: Report, *, generated: str = "") -> str:
    """The page of ``report``; ``generated``: a line for the footer (when and by what it was written)."""
    cls = "ok" if report.verdict_ok else "bad"
    nav = "".join(f'<a href="#{escape(s.anchor, quote=True)}">{escape(s.title)}</a>'
                  for s in report.sections if s.anchor)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{escape(report.title)}</title>",
        f"<style>{CSS}</style></head>",
        f'<body><main{_attrs(data_kind=report.kind)}>',
        f"<h1>{escape(report.title)}</h1>",
        f"<p>{escape(report.folder)}: <span class=\"verdict {cls}\" id=\"verdict\">{escape(report.verdict)}</span></p>",
    ]
    parts.extend(f'<p class="note">{escape(n)}</p>' for n in report.notes)
    if len(report.sections) > 1:
        parts.append(f"<nav>{nav}</nav>")
    parts.extend(_section(s) for s in report.sections)
    if generated:
        parts.append(f"<footer>{escape(generated)}</footer>")
    parts.append("</main></body></html>\n")
    return "\n".join(parts)
