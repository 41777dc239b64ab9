"""The live link's bounded vehicle table: each MAVLink message routed into its vehicle's Track.

Why a module of its own: admission and eviction are the flood defence of the
listener, and they are easier to check apart from the reader thread.

- Messages are routed as the tlog reader routes them
  (:mod:`mavclass.telemetry.routing`): position (LOCAL_POSITION_NED, or
  GLOBAL_POSITION_INT until a LOCAL_POSITION_NED arrives: then the position
  stream restarts on LOCAL, never mixing the two), attitude, the autopilot's
  declaration and the status series (armed, landed, GPS fix, estimator
  health). A heartbeat whose autopilot is MAV_AUTOPILOT_INVALID declares
  nothing and admits no vehicle.
- Flood resistance. The first data sample of an unknown id does not enter
  the table: it waits on *probation* (at most ``PROBATION_PER_VEHICLE *
  max_vehicles`` ids, oldest forgotten first, cheap: one sample each) and the
  id joins the table with its second message, so a flood of one-packet ids
  never touches the table. A HEARTBEAT from a vehicle type joins at once.
  When the table is full, the victim is the one that entered the lowest
  sample-count level first (levels: < 2, < 4, < 8, < ``ESTABLISHED_SAMPLES``
  samples), so ids with k packets only push out ids with fewer; then the
  stalest vehicle seen for less than ``ESTABLISHED_SECONDS`` (a quick burst
  of valid samples cannot push out vehicles that have flown for a while);
  then the stalest of all. The link cannot tell a patient forger from a
  vehicle: that is what signing is for.
"""

from __future__ import annotations

import struct
from typing import Any

from mavclass.telemetry.live_reader import _bad_reason
from mavclass.telemetry.routing import (
    BAD,
    DATA_KINDS,
    HEARTBEAT,
    KIND,
    PARAM,
    Router,
    declares_vehicle,
)
from mavclass.telemetry.track import TEXTS_KEPT, Track

ESTABLISHED_SAMPLES = 20
ESTABLISHED_SECONDS = 2.0
_LEVELS = (2, 4, 8, ESTABLISHED_SAMPLES)  # sample-count levels of vehicles not yet established
_LEVEL_UP = frozenset(_LEVELS)
PROBATION_PER_VEHICLE = 4  # ids with a single data sample kept aside, per table slot
LIVE_STAGE = 256  # samples staged per stream before a vectorised check (flushed every second anyway)

_SAMPLE_TYPES = ("LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT")


def _samples(counts: dict[str, int]) -> int:
    """Data messages a vehicle has sent (its sample-count level, see the module docstring)."""
    return sum(counts.get(k, 0) for k in _SAMPLE_TYPES)



class VehicleTable:
    """Mixin of :class:`mavclass.telemetry.live.LiveLink`: message -> Track, admission, eviction.

    Uses the link's ``_tracks``, ``_probation``, ``_levels``, ``_level_of``, ``_params``, ``_bad``,
    ``_removed_drops``, ``_record`` and counters, all guarded by the link's lock (held by the caller).
    """

    def _handle_safely(self, m: Any, now: float) -> None:
        """One message; whatever it holds, an unexpected failure is counted and never ends the reader."""
        try:
            self._handle(m, now)
        except Exception as exc:  # noqa: BLE001 - hostile input must not stop the link
            self._bad["handler_error"] += 1
            self.last_handler_error = f"{type(exc).__name__}: {exc}"

    def _handle(self, m: Any, now: float) -> None:
        self.packets += 1
        mtype = m._type
        kind = KIND.get(mtype)
        if kind == BAD:
            self._bad[_bad_reason(m)] += 1
            return
        if self._record is not None:  # every good packet, whatever its type
            try:
                self._record.write(struct.pack(">Q", int(now * 1e6)) + m.get_msgbuf())
            except (OSError, ValueError):
                self._bad["record_error"] += 1
        if kind is None:
            if mtype.startswith("UNKNOWN"):
                self._bad["unknown_message"] += 1
            elif mtype == "STATUSTEXT":
                self._note_text(m, now)
            return
        h = m._header
        key = (h.srcSystem, h.srcComponent)
        if kind == PARAM:  # per system: ground stations relay parameters under other component ids
            noted = self._params.note(m)
            if noted is not None:
                for k, t in self._tracks.items():
                    if k[0] == noted[0]:
                        t.set_parameter(noted[1], noted[2])
            return
        tracks = self._tracks
        tr = tracks.get(key)
        if tr is not None:
            tracks.move_to_end(key)
        elif kind == HEARTBEAT:
            if not declares_vehicle(m):
                return  # a ground station, camera, gimbal, companion computer...: not a vehicle
            tr = self._probation.pop(key, None) or self._make_track(key, now)
            self._admit(key, tr, now)
        elif kind in DATA_KINDS:
            tr = self._probation.pop(key, None)
            if tr is None:  # first data sample of an unknown id: on probation, outside the table
                self._on_probation(key, kind, m, now)
                return
            self._admit(key, tr, now)
        else:
            return  # status of an id with no Track: it makes none
        address = getattr(m, "_mavclass_addr", None)
        if address is not None:
            tr.address = address
        tr.route.handle(tr, m, kind)
        counts = tr.message_counts
        counts[mtype] = counts.get(mtype, 0) + 1
        tr.last_seen = now
        if kind in DATA_KINDS:
            n = _samples(counts)
            if n in _LEVEL_UP:
                self._set_level(key, n)

    def _note_text(self, m: Any, now: float) -> None:
        """Keep a vehicle's STATUSTEXT (the newest TEXTS_KEPT, 50 printable characters each) on its Track,
        or on a Track of the same system; text is data for display, never interpreted."""
        h = m._header
        tr = self._tracks.get((h.srcSystem, h.srcComponent))
        if tr is None:
            tr = next((t for k, t in self._tracks.items() if k[0] == h.srcSystem), None)
        if tr is None:
            return
        text = m.text.decode("utf-8", "replace") if isinstance(m.text, (bytes, bytearray)) else str(m.text)
        text = "".join(c if c.isprintable() else " " for c in text.split("\x00", 1)[0][:50])
        tr.texts.append((now, int(m.severity), text))
        del tr.texts[:-TEXTS_KEPT]

    def _make_track(self, key: tuple[int, int], now: float) -> Track:
        tr = Track(key=key, capacity=self.capacity, ring=True, source=self.connection)
        tr.position.stage = tr.attitude.stage = LIVE_STAGE
        tr.first_seen = now
        Router(tr, live=True, stage=LIVE_STAGE)  # kept as tr.route
        self._params.apply(tr)
        return tr

    def _on_probation(self, key: tuple[int, int], kind: int, m: Any, now: float) -> None:
        """Keep the first sample of an unknown id aside (bounded, oldest forgotten), checked at once."""
        tr = self._make_track(key, now)
        tr.route.handle(tr, m, kind)
        tr.position.flush()
        tr.attitude.flush()
        dropped = tr.dropped
        if dropped:  # a rejected first sample (NaN, absurd...): counted, nothing kept
            self._removed_drops.update(dropped)
            return
        tr.message_counts[m._type] = 1
        tr.last_seen = now
        probation = self._probation
        probation[key] = tr
        if len(probation) > self.probation:
            _, old = probation.popitem(last=False)
            self._removed_drops.update(old.dropped)
            self.probation_evicted += 1  # part of ``evicted`` too
            self.evicted += 1

    def _admit(self, key: tuple[int, int], tr: Track, now: float) -> None:
        """Put a Track in the bounded table, evicting one if full (order: see the module docstring)."""
        tracks = self._tracks
        if len(tracks) >= self.max_vehicles:
            victim = None
            for level in self._levels:
                if level:
                    victim = next(iter(level))  # entered this level first
                    break
            if victim is None:
                for k, t in tracks.items():  # stalest first
                    if t.first_seen is None or now - t.first_seen < ESTABLISHED_SECONDS:
                        victim = k
                        break
            if victim is None:
                victim = next(iter(tracks))
            self._forget(victim)
            self.evicted += 1
        tracks[key] = tr
        self._set_level(key, _samples(tr.message_counts))

    def _set_level(self, key: tuple[int, int], samples: int) -> None:
        """File a vehicle under its sample-count level (none once established)."""
        old = self._level_of.pop(key, None)
        if old is not None:
            self._levels[old].pop(key, None)
        for i, limit in enumerate(_LEVELS):
            if samples < limit:
                self._levels[i][key] = None
                self._level_of[key] = i
                break

    def _forget(self, key: tuple[int, int]) -> None:
        t = self._tracks.pop(key)
        old = self._level_of.pop(key, None)
        if old is not None:
            self._levels[old].pop(key, None)
        self._removed_drops.update(t.dropped)
