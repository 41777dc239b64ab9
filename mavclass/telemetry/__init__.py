"""Telemetry: MAVLink bytes and logs become per-vehicle Tracks, Tracks become windows."""
