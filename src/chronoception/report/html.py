"""One self-contained HTML page: figures embedded as PNG (base64), tables, notes.

Opened in a browser it needs nothing else (no scripts, styles or images from
elsewhere). A small inline script records images that fail to load and any script
error into the element ``#page-check`` (JSON), so a headless browser can check the page
the way a reader sees it; the page reads the same without it.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Sequence
from typing import Any

from .figures import FIGURES

__all__ = ["build_report", "table_html"]

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1060px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #ddd; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #444; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.8em 0; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; }
th { background: #f3f3f3; } td.l, th.l { text-align: left; }
.ok { color: #116611; font-weight: bold; } .fail { color: #aa1111; font-weight: bold; }
.note { background: #f8f8f0; border-left: 4px solid #cc9; padding: 0.5em 1em; }
code { background: #f3f3f3; padding: 0 0.2em; }
"""

_CHECK_SCRIPT = """
<script>
(function () {
  var errors = [];
  window.addEventListener("error", function (e) {
    errors.push(String(e.message || "error") + (e.filename ? " @ " + e.filename : ""));
  });
  window.addEventListener("load", function () {
    var imgs = Array.prototype.slice.call(document.images);
    var broken = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); })
                     .map(function (i) { return i.getAttribute("alt"); });
    document.getElementById("page-check").textContent = JSON.stringify(
      {images: imgs.length, broken_images: broken, errors: errors, loaded: true});
  });
})();
</script>
"""


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.{digits}g}" if abs(value) >= 1000 else f"{value:.{digits}f}"
    return html.escape(str(value))


def table_html(
    rows: Sequence[dict[str, Any]], columns: Sequence[tuple[str, str]], digits: int = 3
) -> str:
    """An HTML table of ``rows`` (dicts) with ``columns`` = (key, header) pairs."""
    head = "".join(f"<th>{html.escape(h)}</th>" for _, h in columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{_fmt(r.get(k), digits)}</td>" for k, _ in columns) + "</tr>"
        for r in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def _figure(name: str, png: bytes, first_episode: int) -> str:
    _, title, caption = FIGURES[name]
    data = base64.b64encode(png).decode("ascii")
    caption = caption.replace("first_episode", str(first_episode))
    return (
        f'<figure id="fig-{name}"><img alt="{html.escape(name)}" '
        f'src="data:image/png;base64,{data}">'
        f"<figcaption><b>{html.escape(title)}.</b> {html.escape(caption)} "
        f"(file <code>{name}.png</code>)</figcaption></figure>"
    )


def build_report(
    results: dict[str, Any],
    figures: dict[str, bytes],
    sections: Sequence[tuple[str, str, str]],
    summary_html: str,
) -> str:
    """The page.

    Parameters
    ----------
    results
        What results.json holds (for the parameters, versions and run time).
    figures
        PNG bytes by figure name (keys of :data:`~chronoception.report.figures.FIGURES`).
    sections
        (heading, figure name or "", body HTML) in page order; the body is trusted HTML
        made by the caller (tables from :func:`table_html`, escaped text).
    summary_html
        The headline block (trusted HTML).
    """
    cfg = results["config"]
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>chronoception: reproduction of the paper</title>",
        f"<style>{_STYLE}</style>{_CHECK_SCRIPT}</head><body>",
        "<h1>Teaching robots to perceive time &mdash; reproduction</h1>",
        "<p>Lourenço, Wahlberg &amp; Ventura, <i>Teaching robots to perceive time &mdash; a "
        "reinforcement learning approach</i> (extended version), regenerated from scratch by "
        "<code>chronoception reproduce</code>.</p>",
        summary_html,
    ]
    first = int(cfg["first_episode"])
    for heading, fig, body in sections:
        parts.append(f"<h2>{html.escape(heading)}</h2>")
        if fig:
            parts.append(_figure(fig, figures[fig], first))
        parts.append(body)
    software = results.get("software", {})
    parts.append("<h2>Parameters, software, run time</h2>")
    parts.append(
        "<p>Seed <code>{}</code>, world <code>{}</code>, {} run; run time {:.1f} s.</p>".format(
            html.escape(str(cfg["seed"])),
            html.escape(str(cfg["world"])),
            "quick" if cfg["quick"] else "full",
            float(results.get("run_time_s", float("nan"))),
        )
    )
    parts.append(
        "<table>"
        + "".join(
            f"<tr><th class='l'>{html.escape(k)}</th><td class='l'>{html.escape(str(v))}</td></tr>"
            for k, v in software.items()
        )
        + "</table>"
    )
    parts.append(
        "<details><summary>All parameters (config)</summary><pre>"
        + html.escape(json.dumps(cfg, indent=1))
        + "</pre></details>"
    )
    parts.append('<pre id="page-check" style="display:none">not run</pre>')
    parts.append("</body></html>")
    return "\n".join(parts)
