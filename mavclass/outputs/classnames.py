"""Short class names for narrow table headers (the live table and the ``label`` table)."""

from __future__ import annotations


def short_name(name: str) -> str:
    """Initials of a hyphenated name (fixed-wing: fw), else the first 4 letters (quadcopter: quad)."""
    parts = [x for x in name.split("-") if x]
    return "".join(x[0] for x in parts) if len(parts) > 1 else name[:4]
