"""MAVLink emitter and log writers: simulated trajectories become the bytes and files a real vehicle produces.

- :mod:`sim.mavlink.schedule`: message times and values without bytes (:func:`vehicle_telemetry`);
- :mod:`sim.mavlink.encoder`: MAVLink 2 packets of several vehicles, time-ordered (:func:`encode_stream`);
- :mod:`sim.mavlink.fleet`: simulate N vehicles of given classes with system ids 1..N (:func:`fly_fleet`);
- :mod:`sim.mavlink.streamer`: paced sending to any pymavlink connection, in a thread if wanted;
- :mod:`sim.mavlink.tlog_writer`: ``.tlog`` files; :mod:`sim.mavlink.dataflash_writer`: ArduPilot ``.bin``
  logs in several firmware layouts (``VARIANTS``).
"""

from .dataflash_writer import VARIANTS, DataflashInfo, write_dataflash
from .encoder import EmittedVehicle, declared_mav_type, encode_stream
from .schedule import VehicleTelemetry, vehicle_telemetry
from .tlog_writer import TlogRecorder, write_tlog

__all__ = [
    "VARIANTS", "DataflashInfo", "EmittedVehicle", "TlogRecorder", "VehicleTelemetry",
    "declared_mav_type", "encode_stream", "vehicle_telemetry", "write_dataflash", "write_tlog",
]
