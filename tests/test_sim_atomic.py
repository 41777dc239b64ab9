"""Simulator outputs are written atomically: a write that fails part-way leaves the previous good file.

For each whole-file writer (``.npz`` dataset, trajectory plot, ``.tlog``,
DataFlash ``.bin``): a normal write reads back, and a failure in the middle
of writing leaves the file that was there byte-identical and no temporary
file beside it. The live ``.tlog`` recorder stays a stream read while it
grows, so it is not atomic.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from pymavlink import DFReader, mavutil

import sim.mavlink.dataflash_writer as dataflash_writer
from sim.dataset import Dataset, load_dataset, save_dataset
from sim.mavlink.dataflash_writer import write_dataflash
from sim.mavlink.encoder import EmittedVehicle, encode_stream
from sim.mavlink.schedule import vehicle_telemetry
from sim.mavlink.tlog_writer import TlogRecorder, write_tlog
from sim.plot import plot_dataset


class Boom(RuntimeError):
    """The failure injected part-way through a write."""


def tiny_dataset(seed: int) -> Dataset:
    """A three-trajectory dataset of random numbers: enough for the file format and the plot."""
    rng = np.random.default_rng(seed)
    m, t = 3, 20
    return Dataset(states=rng.normal(size=(m, t, 12)), derivatives=rng.normal(size=(m, t, 12)),
                   time=np.arange(t) / 10.0, labels=np.arange(m),
                   class_names=("quadcopter", "fixed-wing", "helicopter"),
                   scenarios=["hover", "cruise", "hover"], params={"quadcopter": {"m": 1.0}}, seed=seed)


def flight(seconds: float = 2.0, rate: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """A short climbing, turning flight (T, 12)."""
    t = np.arange(int(seconds * rate) + 1) / rate
    x = np.zeros((t.size, 12))
    x[:, 1], x[:, 2], x[:, 4], x[:, 5] = 2 * t, -3 - 0.5 * t, 2.0, -0.5
    x[:, 6], x[:, 8], x[:, 11] = 0.2 * np.sin(t), 0.4 * t, 0.4
    return t, x


@pytest.fixture(scope="module")
def packets() -> list[tuple[float, bytes]]:
    t, x = flight()
    vehicle = EmittedVehicle(3, "quadcopter", 2, vehicle_telemetry(t, x, rng=np.random.default_rng(0)))
    return list(encode_stream([vehicle]))


def assert_only(folder: Path, name: str, content: bytes) -> None:
    """``folder`` holds ``name`` with exactly ``content`` and nothing else (no temporary files)."""
    assert sorted(p.name for p in folder.iterdir()) == [name]
    assert (folder / name).read_bytes() == content


def tlog_packets(path: Path) -> list[bytes]:
    conn = mavutil.mavlink_connection(str(path))
    try:
        out = []
        while (m := conn.recv_match()) is not None:
            out.append(bytes(m.get_msgbuf()))
        return out
    finally:
        conn.close()


def test_sim_imports_nothing_from_mavclass() -> None:
    """The simulator knows nothing of the classifier: importing every sim module loads no mavclass module."""
    code = ("import sys, sim.dataset, sim.plot, sim.mavlink, sim.mavlink.tlog_writer, sim.mavlink.dataflash_writer, "
            "sim.scenarios.missions, sim.scenarios.paper; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'mavclass'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_dataset_round_trip_and_failed_save_keeps_old(tmp_path, monkeypatch) -> None:
    path = save_dataset(tiny_dataset(1), tmp_path / "d.npz")
    back = load_dataset(path)
    np.testing.assert_allclose(back.states, tiny_dataset(1).states.astype(np.float32))
    assert back.scenarios == ["hover", "cruise", "hover"] and back.seed == 1
    good = path.read_bytes()

    real, calls = np.lib.format.write_array, []

    def write_then_fail(fh, arr, **kw) -> None:
        calls.append(1)
        if len(calls) == 4:  # three members already in the zip
            raise Boom("disk full")
        real(fh, arr, **kw)

    monkeypatch.setattr(np.lib.format, "write_array", write_then_fail)
    with pytest.raises(Boom):
        save_dataset(tiny_dataset(2), path)
    assert len(calls) == 4
    assert_only(tmp_path, "d.npz", good)
    assert load_dataset(path).seed == 1


def test_plot_failed_save_keeps_old(tmp_path, monkeypatch) -> None:
    import matplotlib.figure

    path = plot_dataset(tiny_dataset(1), tmp_path / "p.png", per_class=1)
    good = path.read_bytes()
    assert good.startswith(b"\x89PNG")

    def half_then_fail(self, fname, **kw) -> None:
        half = good[: len(good) // 2]  # half a PNG reached the file, then the save failed
        if hasattr(fname, "write"):
            fname.write(half)
        else:
            Path(fname).write_bytes(half)
        raise Boom("renderer crashed")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", half_then_fail)
    with pytest.raises(Boom):
        plot_dataset(tiny_dataset(2), path, per_class=1)
    assert_only(tmp_path, "p.png", good)


def test_tlog_round_trip_and_failing_stream_keeps_old(tmp_path, packets) -> None:
    path = tmp_path / "f.tlog"
    assert write_tlog(path, packets, start_unix=1.7e9) == len(packets)
    assert tlog_packets(path) == [p for _, p in packets]
    good = path.read_bytes()

    def failing() -> Iterator[tuple[float, bytes]]:
        yield from packets[: len(packets) // 2]
        raise Boom("simulator crashed")

    with pytest.raises(Boom):
        write_tlog(path, failing(), start_unix=1.8e9)
    assert_only(tmp_path, "f.tlog", good)


def test_live_recorder_is_a_growing_stream_not_atomic(tmp_path, packets) -> None:
    """The live recorder is read while it grows (``sim --record``): it writes to its path, no temp file."""
    path = tmp_path / "live.tlog"
    with TlogRecorder(path) as rec:
        assert path.exists(), "the recording is visible as soon as it starts"
        for _, p in packets:
            rec.write(p, 1.7e9)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["live.tlog"]
    assert tlog_packets(path) == [p for _, p in packets]


def test_dataflash_round_trip_and_failed_write_keeps_old(tmp_path, monkeypatch) -> None:
    t, x = flight()
    info = write_dataflash(tmp_path / "f.bin", t, x, "quadcopter")
    log = DFReader.DFReader_binary(str(info.path))
    try:
        n_att = 0
        while log.recv_match(type="ATT") is not None:
            n_att += 1
    finally:
        log.close()
    assert n_att == info.messages["ATT"] > 0
    good = info.path.read_bytes()

    real, calls = dataflash_writer.fmt_record, []

    def fmt_then_fail(f: dataflash_writer.LogFormat) -> bytes:
        calls.append(1)
        if len(calls) == 4:  # three FMT records already written
            raise Boom("disk full")
        return real(f)

    monkeypatch.setattr(dataflash_writer, "fmt_record", fmt_then_fail)
    with pytest.raises(Boom):
        write_dataflash(info.path, t, x + 1.0, "quadcopter")
    assert len(calls) == 4
    assert_only(tmp_path, "f.bin", good)
