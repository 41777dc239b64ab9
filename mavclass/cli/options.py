"""Option checks shared by several commands (click callbacks)."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import click

from mavclass.outputs.atomic import is_stdout, replace_target, writes_through


def check_signing_key(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """``--signing-key``: refuse an unusable key before anything starts (the key itself is derived later)."""
    if value is None:
        return None
    from mavclass.telemetry.signing import signing_key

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
        help="Air for simulated missions: gusty (their default: a mean wind and gusts drawn per flight, up to "
             "5-12 m/s by size for randomised rotorcraft and half the slowest cruise for fixed-wings; 3 m/s for "
             "the reference quadcopter, 6 m/s for the other reference airframes) or calm (still air). "
             "The paper family always flies in calm air.",
    )(func)


def check_wind(families: list[str] | tuple[str, ...], wind: str | None) -> None:
    """Refuse ``--wind gusty`` when no chosen family has wind (before anything is simulated)."""
    if wind == "gusty" and "missions" not in families:
        raise click.BadParameter("gusty air needs the missions family (the paper family always flies in calm air)",
                                 param_hint="--wind")


def wind_for(family: str, wind: str | None) -> str | None:
    """The ``--wind`` value a family is simulated with: only missions take it."""
    return wind if family == "missions" else None


def writable_folder_error(folder: Path) -> str | None:
    """Why files cannot be written in ``folder``, or None. Nothing is made: a missing folder is judged by
    its nearest existing ancestor, where a probe file is made and removed (the writers make the folder)."""
    existing = folder
    try:
        while not existing.exists() and existing.parent != existing:
            existing = existing.parent
        if not existing.is_dir():
            return f"cannot write in {folder}: {existing} is not a folder"
        with tempfile.NamedTemporaryFile(dir=existing, prefix=".mavclass-probe-"):
            pass
    except OSError as exc:
        return f"cannot write in {folder}: {exc.strerror or exc}"
    return None


class OutputPath(click.Path):
    """An output file (or, with ``folder``, an output folder), checked when the command line is read: the
    folder it goes in, or if missing the nearest existing one above, must take a file. A wrong place is
    then a usage error before the work, not a traceback after it; the writers make missing folders.

    ``-`` (standard output, unless ``dash=False``: streams that share stdout with other output), a device or
    a FIFO are accepted as they are: they are written through, never replaced (:mod:`mavclass.outputs.atomic`). A
    symlink is judged by the folder of its target, which is what gets replaced."""

    def __init__(self, folder: bool = False, dash: bool = True, appends: bool = False, **kwargs) -> None:
        super().__init__(file_okay=not folder, dir_okay=folder, allow_dash=dash and not folder, **kwargs)
        self.folder = folder
        self.dash = dash
        self.appends = appends  # written by appending (listen --out): an existing file is not replaced

    def convert(self, value, param, ctx):
        if not self.dash and not self.folder and is_stdout(value):
            self.fail("cannot write this to stdout (-): give a file, a FIFO or a device such as /dev/stdout",
                      param, ctx)
        path = super().convert(value, param, ctx)
        if self.folder:
            error = writable_folder_error(Path(path))
        elif writes_through(path):
            error = None  # '-', a device, a FIFO: written in place, nothing made beside it
        else:
            error = writable_folder_error(replace_target(path).parent)
        if error:
            self.fail(error, param, ctx)
        if not self.folder and not self.appends and not writes_through(path):
            name = os.path.abspath(str(path))
            if os.path.isfile(path):
                REPLACED.add(name)  # said by wrote(): never replaced silently
            else:
                REPLACED.discard(name)
        return path


REPLACED: set[str] = set()  # output files that existed when the command line was read (issue 22 item 15)


def wrote(path: str | Path, lines: int | None = None, detail: str = "") -> None:
    """Say on stderr which file a command wrote (stdout stays clean for CSV / JSON): ``wrote PATH`` or
    ``wrote N lines to PATH``, ``-`` shown as stdout; a file that was there before says it was replaced."""
    where = "stdout" if is_stdout(path) else str(path)
    text = f"wrote {lines} lines to {where}" if lines is not None else f"wrote {where}"
    if not is_stdout(path) and os.path.abspath(str(path)) in REPLACED:
        detail = "replaced the file that was there" + (f"; {detail}" if detail else "")
    click.echo(text + (f" ({detail})" if detail else ""), err=True)


@contextlib.contextmanager
def output_errors(path: str | Path | None = None) -> Iterator[None]:
    """A failed write (full disk, /dev/full, a closed pipe) becomes one line on stderr and exit 1, not a
    traceback; the message names the file from the error, else ``path``."""
    try:
        yield
    except OSError as exc:
        name = exc.filename or path or "output"
        raise click.ClickException(f"cannot write {name}: {exc.strerror or exc}") from None


def table_width(is_terminal: bool) -> int | None:
    """Columns a table may use: ``COLUMNS`` when set, else the terminal's width; None (the full, fixed
    layout, nothing cut) when the output goes to a file or a pipe."""
    columns = os.environ.get("COLUMNS", "")
    if columns.isdigit() and int(columns) > 0:
        return int(columns)
    return shutil.get_terminal_size().columns if is_terminal else None


def use_color(is_terminal: bool) -> bool:
    """ANSI colours on a terminal unless NO_COLOR is set (https://no-color.org) or TERM is dumb."""
    return is_terminal and not os.environ.get("NO_COLOR") and os.environ.get("TERM") != "dumb"


def speed_option(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
    """click callback of every ``--speed``: times real time, 0 as fast as the machine can (sim and
    replay agree), never negative or not a number."""
    if value is not None and not value >= 0:
        raise click.BadParameter("must be >= 0 (0: as fast as possible)")
    return value


def origin_option(ctx: click.Context, param: click.Parameter, value: str | None) -> tuple[float, float, float] | None:
    """click callback of ``--origin LAT,LON[,ALT]``: a geodetic origin, or a usage error saying why."""
    if value is None:
        return None
    from mavclass.labelling.geo_export import parse_origin

    try:
        return parse_origin(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None


def positive(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
    """click callback: an optional number that must be > 0 (durations, speeds, window lengths)."""
    if value is not None and not value > 0:
        raise click.BadParameter("must be > 0")
    return value
