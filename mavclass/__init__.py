"""mavclass: tells what kind of aircraft a MAVLink vehicle is from how it moves (PIRNN)."""

__version__ = "0.1.0"
