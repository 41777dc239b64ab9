"""What both pages share: the Jinja2 templates (autoescaped), data safe inside a <script>, the
Content-Security-Policy, and where plotly.js comes from (the ``plotly`` Python package)."""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

HERE = Path(__file__).resolve().parent
STATIC = HERE / "static"
TEMPLATES = HERE / "templates"


def _plotly_js() -> Path:
    """plotly.min.js as the ``plotly`` package ships it (no CDN, no download)."""
    import plotly

    return Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"


PLOTLY_JS = _plotly_js()


@functools.cache
def environment() -> Any:
    """The template environment: autoescape on for every template, undefined names are errors."""
    import jinja2

    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), autoescape=True,
                              undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)


def render(template: str, **values: Any) -> str:
    """One template with ``values`` (strings are HTML-escaped unless marked safe)."""
    return environment().get_template(template).render(**values)


def json_for_script(doc: Any) -> Any:
    """``doc`` as JSON that can sit inside ``<script type="application/json">``: every ``<``, ``>``
    and ``&`` written as a \\u escape, so no text a vehicle sends can close the element. Marked safe
    for the template (escaping it again would break the JSON)."""
    from markupsafe import Markup

    text = json.dumps(doc, allow_nan=False, separators=(",", ":"), default=str)
    text = text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    text = text.replace("\u2028", "\\u2028").replace("\u2029", "\\u2029")
    return Markup(text)


def script_source(path: Path) -> Any:
    """A JavaScript file's text to inline in a ``<script>`` (the report): ``</script`` cannot occur
    in it unescaped, which is checked, not assumed."""
    from markupsafe import Markup

    text = path.read_text(encoding="utf-8")
    if "</script" in text.lower():
        text = text.replace("</script", "<\\/script").replace("</SCRIPT", "<\\/SCRIPT")
    return Markup(text)


def tiles_origin(url: str | None) -> str:
    """scheme://host[:port] of a tile URL template, for the policy ("" without tiles)."""
    if not url:
        return ""
    parts = urlsplit(url.replace("{", "").replace("}", ""))
    if parts.scheme not in ("http", "https") or not parts.netloc:
        return ""
    return f"{parts.scheme}://{parts.netloc}"


def check_tiles(url: str) -> str:
    """A tile URL template must be http(s) with {z}, {x} and {y}; ValueError otherwise."""
    if not tiles_origin(url) or not all(k in url for k in ("{z}", "{x}", "{y}")):
        raise ValueError(f"expected an http(s) URL with {{z}}, {{x}} and {{y}}, got {url!r}")
    return url


def csp(tiles: str | None, host: str = "") -> str:
    """The live page's policy: scripts only from this server, data only from it (and the tiles)."""
    tile = tiles_origin(tiles)
    ws = f" ws://{host}" if host else ""
    return ("default-src 'none'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
            f"img-src 'self' data: blob: {tile}; connect-src 'self'{ws} {tile}; worker-src blob:; "
            "font-src 'self' data:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'").replace("  ", " ")
