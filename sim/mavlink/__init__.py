"""MAVLink emitter and log writers: simulated trajectories become the bytes and files a real vehicle produces.

- :mod:`sim.mavlink.schedule`: message times and values without bytes (:func:`vehicle_telemetry`);
- :mod:`sim.mavlink.encoder`: MAVLink 2 packets of several vehicles, time-ordered (:func:`encode_stream`);
- :mod:`sim.mavlink.fleet`: simulate N vehicles of given classes with system ids 1..N (:func:`fly_fleet`);
- :mod:`sim.mavlink.live_fleet`: a fleet flown and packed chunk by chunk, for streams of any length;
- :mod:`sim.mavlink.streamer`: paced sending to any pymavlink connection, in a thread if wanted;
- :mod:`sim.mavlink.run`: a stream run from a command (worker thread, signals, progress line);
- :mod:`sim.mavlink.demo_fleet`: the demo's vehicles (one spoofer), flown in full or streamed;
- :mod:`sim.mavlink.tlog_writer`: ``.tlog`` files; :mod:`sim.mavlink.dataflash_writer`: ArduPilot ``.bin``
  logs in several firmware layouts (``VARIANTS``).
"""

import importlib
from typing import Any

# name -> submodule; imported on first use, so a streaming simulator does not wait for the log writers
_EXPORTS = {
    "VARIANTS": "dataflash_writer", "DataflashInfo": "dataflash_writer", "write_dataflash": "dataflash_writer",
    "EmittedVehicle": "encoder", "declared_mav_type": "encoder", "encode_stream": "encoder",
    "VehicleTelemetry": "schedule", "vehicle_telemetry": "schedule",
    "TlogRecorder": "tlog_writer", "write_tlog": "tlog_writer",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
