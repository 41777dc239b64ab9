"""What the listener knows about one vehicle at one moment: a table row, a JSON line.

Kept apart from the loop (:mod:`mavclass.live.monitor`) so the table and the JSON
writer depend on the records only, not on the loop that fills them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import IO, Any


@dataclass
class VehicleStatus:
    """What the listener knows about one vehicle at one moment (one table row, one JSON line)."""

    time: float  # UNIX seconds when this status was computed
    system_id: int
    component_id: int
    declared: str | None = None  # declared class (any multirotor: quadcopter; vtol), None when generic/unknown
    declared_name: str | None = None  # what it declares, class or not ("generic", "hexarotor"...)
    mav_type: int | None = None
    label: str | None = None  # the latest window's verdict (mavclass.verdicts.verdict), None while the first window fills
    confidences: dict[str, float] = field(default_factory=dict)  # calibrated class probabilities of that window
    label_confidence: float | None = None  # of the verdict (rotorcraft: both rotorcraft together)
    mismatch: bool = False
    reason: str = ""
    motion: float | None = None
    spread: float | None = None  # horizontal velocity spread of the window, m/s (manoeuvre >= 0.5)
    # the class that fits best over every informative window seen of this vehicle (mavclass.verdicts.evidence)
    flight_label: str | None = None
    flight_confidence: float | None = None
    flight_windows: int = 0
    flight_manoeuvring: int = 0  # of them, windows with a horizontal manoeuvre (none: a rotorcraft type is a guess)
    flight_mismatch: bool = False  # the since-seen evidence confidently contradicts the declared type
    flight_probabilities: dict[str, float] = field(default_factory=dict)
    flight_reason: str = ""  # why the since-seen verdict is not a class (invalid, unfamiliar, vtol phases...)
    # the since-seen body roll trim fit (the tail rotor's evidence, mavclass.verdicts.trim_evidence), None before
    # 20 steady seconds: it firms up as the heading spread grows
    flight_roll_trim_deg: float | None = None
    flight_roll_trim_se_deg: float | None = None
    flight_heading_spread_deg: float | None = None
    window_fill: float = 0.0  # 0..1 share of the window that has data
    rates: dict[str, float] = field(default_factory=dict)  # message name -> Hz
    age: float | None = None  # seconds since the last message from this vehicle
    messages: int = 0
    latency: float | None = None  # seconds from newest sample received to this label
    t_window_end: float | None = None  # vehicle clock (s) of the window's last sample
    classified: bool = False  # True when this status carries a fresh classification

    @property
    def key(self) -> tuple[int, int]:
        return (self.system_id, self.component_id)

    @property
    def confidence(self) -> float | None:
        if self.label_confidence is not None:
            return self.label_confidence if math.isfinite(self.label_confidence) else None
        if self.label in self.confidences:
            return self.confidences[self.label]
        return max(self.confidences.values()) if self.confidences else None

    def to_json(self, bad_packets: dict[str, int] | None = None) -> dict[str, Any]:
        """The JSON-line object: the contract keys first, then extras."""
        doc: dict[str, Any] = {
            "time": round(self.time, 3),
            "system_id": self.system_id,
            "component_id": self.component_id,
            "declared": self.declared,
            "label": self.label,
            "confidences": {k: _finite(v, 4) for k, v in self.confidences.items()},
            "mismatch": bool(self.mismatch),
            "confidence": _finite(self.confidence, 4),
            "reason": self.reason,
            "declared_name": self.declared_name,
            "mav_type": self.mav_type,
            "motion": _finite(self.motion, 3),
            "horizontal_spread": _finite(self.spread, 3),
            "flight_label": self.flight_label,
            "flight_confidence": _finite(self.flight_confidence, 4),
            "flight_probabilities": {k: _finite(v, 4) for k, v in self.flight_probabilities.items()},
            "flight_windows": self.flight_windows,
            "flight_manoeuvring": self.flight_manoeuvring,
            "flight_mismatch": bool(self.flight_mismatch),
            "flight_reason": self.flight_reason,
            "flight_roll_trim_deg": _finite(self.flight_roll_trim_deg, 3),
            "flight_roll_trim_se_deg": _finite(self.flight_roll_trim_se_deg, 3),
            "flight_heading_spread_deg": _finite(self.flight_heading_spread_deg, 1),
            "window_fill": round(self.window_fill, 3),
            "rates": {k: _finite(v, 2) for k, v in self.rates.items()},
            "age": _finite(self.age, 3),
            "messages": self.messages,
            "latency": _finite(self.latency, 4),
            "t_window_end": _finite(self.t_window_end, 3),
        }
        if bad_packets is not None:
            doc["bad_packets"] = dict(bad_packets)
        return doc


# what a classification sets on a status, kept on the fresh status of each poll until the next one
CLASSIFICATION_FIELDS = ("label", "confidences", "label_confidence", "reason", "motion", "spread", "latency",
                         "t_window_end", "flight_label", "flight_confidence", "flight_probabilities",
                         "flight_windows", "flight_manoeuvring", "flight_reason", "flight_roll_trim_deg",
                         "flight_roll_trim_se_deg", "flight_heading_spread_deg")


def _finite(value: float | None, ndigits: int) -> float | None:
    """JSON has no NaN/Inf: map them to null."""
    if value is None:
        return None
    value = float(value)
    return round(value, ndigits) if math.isfinite(value) else None


class JsonLineSink:
    """Writes statuses as JSON lines to any number of streams, flushing each line.

    A line is written whole or not at all (one ``write`` call), so an interrupted
    run leaves complete lines behind. A stream that fails (a closed pipe, a full
    disk) is dropped and its error kept in ``errors``; ``open`` turns false when
    no stream is left, so the caller can stop.
    """

    def __init__(self, streams: Iterable[IO[str]]) -> None:
        self.streams = list(streams)
        self.lines = 0
        self.errors: list[str] = []
        self.broken_pipe = False

    @property
    def open(self) -> bool:
        return bool(self.streams)

    def write(self, status: VehicleStatus, bad_packets: dict[str, int] | None = None) -> None:
        line = json.dumps(status.to_json(bad_packets), allow_nan=False) + "\n"
        for stream in list(self.streams):
            try:
                stream.write(line)
                stream.flush()
            except BrokenPipeError:  # the reader of a pipe went away (| head): not an error
                self.broken_pipe = True
                self.streams.remove(stream)
            except (OSError, ValueError) as exc:
                self.errors.append(f"{getattr(stream, 'name', 'output')}: {type(exc).__name__}: {exc}")
                self.streams.remove(stream)
        self.lines += 1

    def flush(self) -> None:
        for stream in self.streams:
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
