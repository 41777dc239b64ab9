"""mavclass: tells what kind of aircraft a MAVLink vehicle is from how it moves (PIRNN)."""

__version__ = "0.1.0"

# The public API (mavclass/api.py), imported on first use so `import mavclass` stays light.
__all__ = ["VehicleLabel", "label_log", "load_model", "read_log"]


def __getattr__(name: str):
    if name in __all__:
        from mavclass import api

        return getattr(api, name)
    raise AttributeError(f"module 'mavclass' has no attribute {name!r}")
