"""The report's HTML building blocks: text already HTML, escaped cells, tables, embedded images, the
page templates under ``ripjax/viz/templates/``.  Private to :mod:`ripjax.viz` (the report and its parts)."""

from __future__ import annotations

import base64
import html
import io
from importlib import resources
from string import Template
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterable

    from matplotlib.figure import Figure

__all__ = ["Html", "esc", "page_template", "html_table", "img_tag", "html_figure", "png_bytes"]


class Html(str):
    """Text that is already HTML (not escaped again)."""


def esc(v: object) -> str:
    return v if isinstance(v, Html) else html.escape(str(v))


def page_template(name: str) -> Template:
    return Template(resources.files("ripjax.viz").joinpath("templates", name).read_text(encoding="utf-8"))


def html_table(head: Iterable, rows: Iterable[Iterable], *, cls: str = "",
               group: Iterable[tuple[str, int]] | None = None) -> Html:
    """An HTML table: ``head`` a list of header cells, ``rows`` lists of cells; a cell is text or a
    ``(text, css_class)`` pair.  ``group``: an optional first header row of ``(text, colspan)``; a
    group of one column spans both header rows (and has no entry in ``head``)."""

    def cell(tag, c):
        text, klass = c if isinstance(c, tuple) else (c, "")
        return f"<{tag}{f' class={klass!r}' if klass else ''}>{esc(text)}</{tag}>"

    thead = ""
    if group:
        thead += "<tr>" + "".join(f"<th class='group' colspan='{n}'>{esc(t)}</th>" if n > 1 else
                                  f"<th rowspan='2'>{esc(t)}</th>" for t, n in group) + "</tr>"
    thead += "<tr>" + "".join(cell("th", h) for h in head) + "</tr>"
    body = "".join("<tr>" + "".join(cell("td", c) for c in r) + "</tr>" for r in rows)
    return Html(f"<table{f' class={cls!r}' if cls else ''}><thead>{thead}</thead><tbody>{body}</tbody></table>")


def img_tag(data: bytes, mime: str = "image/png", alt: str = "") -> str:
    return f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{base64.b64encode(data).decode("ascii")}">'


def html_figure(data: bytes, caption: str, mime: str = "image/png") -> Html:
    return Html(f"<figure>{img_tag(data, mime, caption)}<figcaption>{html.escape(caption)}</figcaption></figure>")


def png_bytes(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()
