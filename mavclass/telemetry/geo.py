"""Geodetic fixes -> local NED metres about an origin (pymap3d's WGS-84 conversion).

Ground-station tlogs often carry GLOBAL_POSITION_INT without LOCAL_POSITION_NED,
and old DataFlash logs carry GPS / POS without EKF messages: the position
stream is then made from latitude, longitude and altitude about the first
valid fix. A flat-earth "metres per degree" shortcut is wrong by a few
metres over a kilometre and at high latitude; pymap3d is exact and vectorised.
"""

from __future__ import annotations

import numpy as np


def valid_fix(lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
    """Mask of real fixes: finite, inside the globe, not the (0, 0) a receiver without a fix reports."""
    lat = np.asarray(lat_deg, dtype=np.float64)
    lon = np.asarray(lon_deg, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return (np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)
                & ~((lat == 0.0) & (lon == 0.0)))


def geodetic_to_ned(lat_deg, lon_deg, alt_m, origin: tuple[float, float, float]) -> np.ndarray:
    """(n, 3) north, east, down metres of WGS-84 points (degrees, metres AMSL) about ``origin`` (lat, lon, alt).

    Altitudes are taken as heights above the ellipsoid on both sides, so the
    geoid offset cancels in the difference (it changes by centimetres over a flight).
    """
    import pymap3d

    lat = np.atleast_1d(np.asarray(lat_deg, dtype=np.float64))
    lon = np.atleast_1d(np.asarray(lon_deg, dtype=np.float64))
    alt = np.atleast_1d(np.asarray(alt_m, dtype=np.float64))
    with np.errstate(all="ignore"):  # non-finite inputs give non-finite outputs, dropped by the Track
        n, e, d = pymap3d.geodetic2ned(lat, lon, alt, float(origin[0]), float(origin[1]), float(origin[2]))
    return np.stack([np.asarray(n, np.float64), np.asarray(e, np.float64), np.asarray(d, np.float64)], axis=1)


def course_to_ne(speed: np.ndarray, course_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """North and east velocity from ground speed (m/s) and course over ground (degrees from north)."""
    c = np.radians(np.asarray(course_deg, dtype=np.float64))
    s = np.asarray(speed, dtype=np.float64)
    return s * np.cos(c), s * np.sin(c)
