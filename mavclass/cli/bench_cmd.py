"""``mavclass bench``: a group of benchmarks, each printing medians and ratios against a baseline."""

from __future__ import annotations

import click

from mavclass.cli.main import LazyGroup

BENCHES: dict[str, tuple[str, str]] = {
    "sim": ("mavclass.bench.sim_bench:bench_sim", "Time paper-scale dataset generation."),
    "dataset": ("mavclass.bench.dataset_bench:bench_dataset", "mavclass dataset vs the simulation it saves."),
    "tlog": ("mavclass.bench.tlog_bench:bench_tlog", "Tlog reading rate vs pymavlink alone."),
    "model": ("mavclass.bench.model_bench:bench_model", "Classification latency and throughput."),
    "train": ("mavclass.bench.train_bench:bench_train", "Accuracy reached within a training budget."),
    "live": ("mavclass.bench.live_bench:bench_live", "Many simulated vehicles into one listener."),
    "label": ("mavclass.bench.label_bench:bench_label", "Batch labelling rate vs pymavlink alone."),
    "fuzz": ("mavclass.bench.fuzz_bench:bench_fuzz", "Hostile packets and corrupted logs."),
    "stream": ("mavclass.bench.stream_bench:bench_stream", "First-packet latency of mavclass sim."),
    "forward": ("mavclass.bench.forward_bench:bench_forward", "Latency listen --forward adds vs loopback UDP."),
}


@click.group(cls=LazyGroup, lazy=BENCHES)
def bench() -> None:
    """Benchmarks (speed and memory figures; run them on a quiet machine)."""
