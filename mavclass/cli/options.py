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


def wind_option(func):
    """``--wind gusty|calm``: the air simulated missions fly in (the paper family is always calm)."""
    from sim.scenarios import WINDS

    return click.option(
        "--wind", type=click.Choice(list(WINDS)), default=None,
        help="Air for simulated missions: gusty (their default: a mean wind of up to 3 m/s for the quadcopter, "
             "6 m/s for the others, and gusts) or calm (still air). The paper family always flies in calm air.",
    )(func)


def check_wind(families: list[str] | tuple[str, ...], wind: str | None) -> None:
    """Refuse ``--wind gusty`` when no chosen family has wind (before anything is simulated)."""
    if wind == "gusty" and "missions" not in families:
        raise click.BadParameter("gusty air needs the missions family (the paper family always flies in calm air)",
                                 param_hint="--wind")


def wind_for(family: str, wind: str | None) -> str | None:
    """The ``--wind`` value a family is simulated with: only missions take it."""
    return wind if family == "missions" else None
