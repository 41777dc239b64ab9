"""Test helper: the states of a streamed flight (sim/chunked.py) put back together, to compare
with the whole-flight integration."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


def chunked_states(flights, steps: Iterable[int]) -> np.ndarray:
    """(N, T, 12) states of ``flights`` advanced by each of ``steps`` in turn, the start included."""
    parts = [flights.state[:, None]]
    for m in steps:
        parts.append(flights.advance(m)[1][:, 1:])
    return np.concatenate(parts, axis=1)
