"""Dataset files (issue 23 item 3): stored, not deflated, members (writing costs what copying the bytes
costs), and files of the former deflated format load exactly as before through ``load_dataset``."""

from __future__ import annotations

import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sim.dataset import _ZIP_TIME, _fields, generate_dataset, load_dataset, save_dataset


@pytest.fixture(scope="module")
def small() -> object:
    return generate_dataset("paper", 4, 2.0, 50.0, seed=7, progress=False)


def _write_deflated(ds, path: Path) -> None:
    """A file as ``save_dataset`` wrote it before issue 23: every member deflated."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
        for key, arr in _fields(ds).items():
            info = zipfile.ZipInfo(key + ".npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, arr, allow_pickle=False)


def test_members_are_stored_uncompressed(small, tmp_path: Path) -> None:
    path = save_dataset(small, tmp_path / "ds.npz")
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
    assert infos and all(i.compress_type == zipfile.ZIP_STORED for i in infos)
    states = next(i for i in infos if i.filename == "states.npy")
    assert states.file_size == states.compress_size >= small.states.size * 4  # float32, as stored


def test_former_deflated_files_load_the_same(small, tmp_path: Path) -> None:
    old, new = tmp_path / "old.npz", tmp_path / "new.npz"
    _write_deflated(small, old)
    save_dataset(small, new)
    a, b = load_dataset(old), load_dataset(new)
    for name in ("states", "derivatives", "time", "labels"):
        got, want = getattr(a, name), getattr(b, name)
        assert got.dtype == want.dtype and np.array_equal(got, want), name
    assert (a.class_names, a.scenarios, a.params, a.seed, a.family, a.rate, a.seconds, a.wind) == \
        (b.class_names, b.scenarios, b.params, b.seed, b.family, b.rate, b.seconds, b.wind)
    assert np.array_equal(b.states, small.states.astype(np.float32))


def test_writing_is_not_slower_than_deflating(tmp_path: Path) -> None:
    """A few MB of trajectories: the stored write is faster than the former deflated one (medians of 3)."""
    ds = generate_dataset("paper", 30, 10.0, 100.0, seed=1, progress=False)  # 90 x 1000 samples, ~10 MB

    def median_seconds(write) -> float:
        times = []
        for k in range(3):
            start = time.perf_counter()
            write(tmp_path / f"t{k}.npz")
            times.append(time.perf_counter() - start)
        return sorted(times)[1]

    stored = median_seconds(lambda p: save_dataset(ds, p))
    deflated = median_seconds(lambda p: _write_deflated(ds, p))
    assert stored < deflated, (stored, deflated)
