"""Option checks shared by several commands (click callbacks)."""

from __future__ import annotations

import click


def check_signing_key(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """``--signing-key``: refuse an unusable key before anything starts (the key itself is derived later)."""
    if value is None:
        return None
    from ..telemetry.signing import signing_key

    try:
        signing_key(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    return value
