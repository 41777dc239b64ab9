"""``--web`` and ``--tiles`` of ``listen`` and ``demo``: checked before anything starts, and the page
opened (:class:`mavclass.web.view.LiveView`) with its errors as one line."""

from __future__ import annotations

from typing import Any

import click


def check_web(web: str | None, tiles: str | None) -> None:
    """``--web [HOST:]PORT`` and ``--tiles URL`` checked before anything starts (usage errors, exit 2)."""
    if web is None:
        if tiles is not None:
            raise click.BadParameter("needs --web", param_hint="--tiles")
        return
    from mavclass.web.page import check_tiles
    from mavclass.web.server import parse_bind

    for value, hint, check in ((web, "--web", parse_bind), (tiles, "--tiles", check_tiles)):
        try:
            if value is not None:
                check(value)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint=hint) from None


def open_view(web: str | None, tiles: str | None, classifier: Any, title: str, connection: str) -> Any:
    """The live web page (bound and serving), or None without ``--web``; a busy port is one line."""
    if web is None:
        return None
    from mavclass.web.server import WebError
    from mavclass.web.view import LiveView

    try:
        return LiveView(web, classifier.class_names, title=title, window=float(classifier.window_seconds),
                        tiles=tiles, connection=connection, say=lambda line: click.echo(f"mavclass: {line}", err=True))
    except WebError as exc:
        raise click.ClickException(str(exc)) from None


WEB_HELP = ("Serve a live web page of the vehicles (map, table, verdict history) on [HOST:]PORT "
            "(default host 127.0.0.1; read-only).")
TILES_HELP = "With --web: map tiles from this server (http://HOST/{z}/{x}/{y}.png); default: a metric grid."
