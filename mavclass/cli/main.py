"""The ``mavclass`` click group; commands load lazily so ``--help`` stays fast (torch is slow to import)."""

from __future__ import annotations

import importlib

import click

# command name -> "module:attribute" of its click command; each module is a thin wrapper.
COMMANDS: dict[str, tuple[str, str]] = {
    "sim": ("mavclass.cli.sim_cmd:sim", "Simulate vehicles and stream their MAVLink telemetry."),
    "listen": ("mavclass.cli.listen_cmd:listen", "Classify live MAVLink vehicles in a table."),
    "label": ("mavclass.cli.label_cmd:label", "Label the vehicles in .tlog / .bin / .ulg logs (verdicts, fleet scores)."),
    "demo": ("mavclass.cli.demo_cmd:demo", "Simulator plus live classifier on 127.0.0.1."),
    "dataset": ("mavclass.cli.dataset_cmd:dataset", "Write a simulated training dataset (.npz)."),
    "train": ("mavclass.cli.train_cmd:train", "Train a PIRNN model."),
    "evaluate": ("mavclass.cli.evaluate_cmd:evaluate", "Evaluate a model on unseen simulated data."),
    "calibrate": ("mavclass.cli.calibrate_cmd:calibrate", "Fit a model's confidence calibration (held-out flights)."),
    "bench": ("mavclass.cli.bench_cmd:bench", "Benchmarks that print speed figures."),
}


class LazyGroup(click.Group):
    """A click group whose subcommands are imported only when invoked."""

    def __init__(self, *args, lazy: dict[str, tuple[str, str]] | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.lazy = dict(lazy or {})

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(self.lazy))

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in self.lazy:
            target, _ = self.lazy[name]
            module_name, attr = target.split(":")
            try:
                module = importlib.import_module(module_name)
            except ModuleNotFoundError as exc:
                if exc.name != module_name:
                    raise
                raise click.ClickException(f"command {name!r} is not available yet") from None
            return getattr(module, attr)
        return super().get_command(ctx, name)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, self.lazy[name][1]) for name in self.list_commands(ctx) if name in self.lazy]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group(cls=LazyGroup, lazy=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="mavclass")
def cli() -> None:
    """Tell what kind of aircraft a MAVLink vehicle is (quadcopter, fixed-wing, helicopter)
    from how it moves, with the PIRNN method, live over UDP or from .tlog / .bin / .ulg logs."""
