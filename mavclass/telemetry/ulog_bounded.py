"""pyulog, bounded: a ULog parser whose containers and per-topic message counts have caps.

A long or hostile ``.ulg`` cannot take unbounded memory: the topics
:mod:`mavclass.telemetry.ulog` reads are capped at a multiple of the Track
capacity, everything else pyulog keeps (texts, parameters, formats, dropouts,
info) at fixed limits, and a format cannot nest without end. Damaged files
raise :class:`TelemetryFileError` with a one-line reason.
"""

from __future__ import annotations

from typing import Any

from pyulog import ULog

from mavclass.telemetry.errors import TelemetryFileError, require_log_file
from mavclass.telemetry.quiet import _quiet

# topic -> cap on its messages, in multiples of ``capacity`` (gyros run faster than the attitude)
TOPICS: dict[str, int] = {
    "vehicle_local_position": 1, "vehicle_global_position": 1, "vehicle_attitude": 1,
    "vehicle_angular_velocity": 4, "sensor_combined": 4, "vehicle_status": 1,
    "vehicle_land_detected": 1, "vehicle_gps_position": 1, "sensor_gps": 1,
}
MAX_FIELDS = 4096  # flattened fields of one topic's format (PX4's largest have a few hundred)
MAX_ITEMS = 20_000  # logged texts, parameter changes, dropouts, formats, parameters kept
MAX_INFO = 1000  # info keys kept (values up to 64 KiB each)


# ---- pyulog, bounded ------------------------------------------------------------------------
class _BoundedList(list):
    """A list whose ``append`` ignores items beyond ``limit`` (nested lists are bounded too)."""

    def __init__(self, limit: int, items: Any = ()) -> None:
        super().__init__(_bounded(x, limit) for x in list(items)[:limit])
        self.limit = limit

    def append(self, item: Any) -> None:
        if len(self) < self.limit:
            super().append(_bounded(item, self.limit))


class _BoundedDict(dict):
    """A dict that ignores new keys beyond ``limit`` (list and dict values are bounded too)."""

    def __init__(self, limit: int) -> None:
        super().__init__()
        self.limit = limit

    def __setitem__(self, key: Any, value: Any) -> None:
        if key in self or len(self) < self.limit:
            super().__setitem__(key, _bounded(value, self.limit))


def _bounded(value: Any, limit: int) -> Any:
    if isinstance(value, list) and not isinstance(value, _BoundedList):
        return _BoundedList(limit, value)
    if isinstance(value, dict) and not isinstance(value, _BoundedDict):
        out = _BoundedDict(limit)
        for k, v in value.items():
            out[k] = v
        return out
    return value


def _format_work(type_name: str, formats: dict, memo: dict, depth: int = 0) -> int:
    """Flattened fields (and nested expansions) of a format, raising ValueError beyond MAX_FIELDS.

    pyulog flattens nested and array types recursively; a hostile format
    (self-reference, arrays of arrays) would recurse without end or expand to
    billions of fields.
    """
    if type_name in memo:
        return memo[type_name]
    if depth > 16:
        raise ValueError("format nested too deep")
    memo[type_name] = MAX_FIELDS + 1  # a cycle counts as too large
    work = 0
    for sub_type, size, _ in formats[type_name].fields:
        one = 1 if sub_type in ULog._UNPACK_TYPES else 1 + _format_work(sub_type, formats, memo, depth + 1)
        work += one * max(size, 1)
        if work > MAX_FIELDS:
            raise ValueError(f"format {type_name} too large")
    memo[type_name] = work
    return work


class _AddLogged(ULog._MessageAddLogged):
    """A subscription: parsed only for instance 0 of the topics read here, with a bounded format."""

    def __init__(self, data: bytes, header: Any, message_formats: dict) -> None:
        self.multi_id = data[0]
        self.msg_id = int.from_bytes(data[1:3], "little")
        self.message_name = ULog.parse_string(data[3:])
        if self.message_name not in TOPICS or self.multi_id != 0:
            self.message_name = "\0ignored"  # pyulog then files its msg_id as filtered
            return
        _format_work(self.message_name, message_formats, {})
        super().__init__(data, header, message_formats)
        if "timestamp" not in self.dtype.names:
            raise ValueError(f"{self.message_name} has no timestamp")


class _Data(ULog._MessageData):
    """A data message, counted, and dropped once its topic has reached its cap.

    pyulog's own ``initialize`` inlined for the two common cases (a filtered topic, a kept one: one
    Python call per message, not two); an id without a subscription goes to pyulog's, which warns."""

    def initialize(self, data: bytes, header: Any, subscriptions: dict, ulog_object: Any) -> bool:
        ulog_object.n_data += 1
        msg_id, = ULog._unpack_ushort(data[:2])  # struct.error on a cut message, as in pyulog's
        sub = subscriptions.get(msg_id)
        if sub is None:
            if msg_id in ulog_object._filtered_message_ids:
                self.timestamp = 0
                return False
            return super().initialize(data, header, subscriptions, ulog_object)
        name = sub.message_name
        seen = ulog_object.per_topic.get(name, 0)
        if seen >= ulog_object.caps[name]:
            ulog_object.capped.add(name)
            self.timestamp = 0
            return False
        ulog_object.per_topic[name] = seen + 1
        size = sub.dtype.itemsize
        data_size = len(data) - 2
        if data_size < size or data_size > sub.max_data_size:  # corrupt: skipped (pyulog's rule)
            self.timestamp = 0
            return True
        sub.buffer += data[2:2 + size]
        t_off = sub.timestamp_offset + 2
        self.timestamp, = ULog._unpack_uint64(data[t_off:t_off + 8])
        return False


class _Header(ULog._MessageHeader):
    """pyulog's message header, noting on its log how many bytes each header read returned: pyulog stops
    quietly at a short read, and the file is cut unless its last read was an empty one (no message)."""

    def __init__(self, owner: Any) -> None:
        super().__init__()
        self.owner = owner

    def initialize(self, data: bytes) -> None:
        self.owner.header_read = len(data)
        self.msg_size, self.msg_type = ULog._unpack_ushort_byte(data)


class _BoundedULog(ULog):
    """pyulog's parser with bounded containers and per-topic caps (see the module docstring)."""

    _MessageAddLogged = _AddLogged
    _MessageData = _Data

    def _MessageHeader(self) -> _Header:  # pyulog calls it by this name; each header reports to this log
        return _Header(self)

    def _read_file_data(self, message_name_filter_list: Any, read_until: Any = None) -> None:
        self.header_read = -1
        super()._read_file_data(message_name_filter_list, read_until)
        # where the data section's reading ended: a cut file ends in a short header or payload read
        self.cut = self.header_read != 0 and self._file_handle.tell() >= self.file_size

    def __init__(self, handle: Any, capacity: int, file_size: int) -> None:
        super().__init__(None)
        self.file_size = file_size
        self.cut = False
        self.n_data = 0
        self.per_topic: dict[str, int] = {}
        self.capped: set[str] = set()
        self.caps = {name: factor * capacity for name, factor in TOPICS.items()}
        self._msg_info_dict = _BoundedDict(MAX_INFO)
        self._msg_info_dict_types = _BoundedDict(MAX_INFO)
        self._msg_info_multiple_dict = _BoundedDict(MAX_INFO)
        self._msg_info_multiple_dict_types = _BoundedDict(MAX_INFO)
        self._initial_parameters = _BoundedDict(MAX_ITEMS)
        self._default_parameters = _BoundedDict(MAX_ITEMS)
        self._changed_parameters = _BoundedList(MAX_ITEMS)
        self._message_formats = _BoundedDict(MAX_ITEMS)
        self._logged_messages = _BoundedList(MAX_ITEMS)
        self._logged_messages_tagged = _BoundedDict(MAX_ITEMS)
        self._dropouts = _BoundedList(MAX_ITEMS)
        self._load_file(handle, list(TOPICS))


def _open(path: str, capacity: int) -> _BoundedULog:
    """Parse a .ulg with clean errors: TelemetryFileError with a one-line reason."""
    require_log_file(path)
    try:
        with open(path, "rb") as f:
            if f.read(7) != ULog.HEADER_BYTES:
                raise TelemetryFileError(f"{path}: not a ULog file (no 'ULog' header)")
            f.seek(0, 2)
            size = f.tell()
            f.seek(0)
            with _quiet():
                log = _BoundedULog(f, capacity, size)
            return log
    except TelemetryFileError:
        raise
    except (Exception, RecursionError) as exc:  # pyulog raises many kinds on damaged files
        reason = str(exc).splitlines()[0] if str(exc) else ""
        raise TelemetryFileError(f"{path}: not a readable ULog file ({type(exc).__name__}: {reason})") from exc
