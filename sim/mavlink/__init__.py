"""MAVLink emitter and log writers: simulated trajectories become the bytes and files a real vehicle produces.

- :mod:`sim.mavlink.schedule`: message times and values without bytes (:func:`vehicle_telemetry`);
- :mod:`sim.mavlink.encoder`: MAVLink 2 packets of several vehicles, time-ordered (:func:`encode_stream`);
- :mod:`sim.mavlink.streamer`: paced sending to any pymavlink connection, in a thread if wanted;
- :mod:`sim.mavlink.tlog_writer`: ``.tlog`` files; :mod:`sim.mavlink.dataflash_writer`: ArduPilot ``.bin`` logs.
"""

from .schedule import VehicleTelemetry, vehicle_telemetry

__all__ = ["VehicleTelemetry", "vehicle_telemetry"]
