"""``label --geojson FILE`` / ``--kml FILE``: the labelled flight paths on the globe, one line per window
coloured by its verdict, for map tools beside mavlogdump and Flight Review (issue 22 item 21).

A path is in local NED metres; it goes on the globe about the vehicle's geodetic origin when the log
gives one (a GLOBAL_POSITION_INT or DataFlash POS / GPS position: the first fix), else about ``origin``
(``--origin LAT,LON[,ALT]``); a vehicle with neither is left out and named (:attr:`GeoExport.skipped`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any
from xml.sax.saxutils import escape

import numpy as np

from mavclass.labelling.report import LabelReport

# Verdict colours (#RRGGBB), the plot's palette: classes C0-C2, rotorcraft black, ambiguous grey, the rest
VERDICT_COLOURS = {"quadcopter": "#1f77b4", "fixed-wing": "#ff7f0e", "helicopter": "#2ca02c",
                   "rotorcraft": "#000000", "ambiguous": "#999999"}
OTHER_COLOUR = "#bcbd22"  # invalid, unfamiliar


@dataclass
class GeoExport:
    """Features (GeoJSON dicts) of every placed window, and the vehicles left out with why."""

    features: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    def geojson(self) -> str:
        """An RFC 7946 FeatureCollection (longitude, latitude, altitude in metres)."""
        lines = ",\n".join(json.dumps(f, separators=(",", ":"), allow_nan=False) for f in self.features)
        return '{"type":"FeatureCollection","features":[\n' + lines + "\n]}\n"  # a feature per line

    def kml(self) -> str:
        """A KML document: one styled LineString Placemark per window, in a Folder per vehicle."""
        styles = {f["properties"]["colour"] for f in self.features}
        parts = ['<?xml version="1.0" encoding="UTF-8"?>', '<kml xmlns="http://www.opengis.net/kml/2.2">',
                 "<Document>", "<name>mavclass label</name>"]
        for colour in sorted(styles):
            parts.append(f'<Style id="c{colour[1:]}"><LineStyle><color>{_kml_colour(colour)}</color>'
                         "<width>3</width></LineStyle></Style>")
        folders: dict[str, list[dict[str, Any]]] = {}
        for f in self.features:
            p = f["properties"]
            folders.setdefault(f"{p['file']} sys {p['system_id']}/{p['component_id']}", []).append(f)
        for name, feats in folders.items():
            parts.append(f"<Folder><name>{escape(name)}</name>")
            for f in feats:
                p = f["properties"]
                coords = " ".join(f"{lon:.7f},{lat:.7f},{alt:.1f}" for lon, lat, alt in f["geometry"]["coordinates"])
                conf = "" if p["confidence"] is None else f" {p['confidence']:.2f}"
                parts.append(f"<Placemark><name>{escape(p['label'])}{conf}</name>"
                             f"<description>window {p['window']}"
                             + ("" if p["t_start"] is None else f" from t = {p['t_start']:.1f} s (vehicle clock)")
                             + "</description>"
                             f"<styleUrl>#c{p['colour'][1:]}</styleUrl><LineString><altitudeMode>absolute"
                             f"</altitudeMode><coordinates>{coords}</coordinates></LineString></Placemark>")
            parts.append("</Folder>")
        parts += ["</Document>", "</kml>"]
        return "\n".join(parts) + "\n"


def _kml_colour(rgb: str) -> str:
    """KML's aabbggrr from #rrggbb (opaque)."""
    return f"ff{rgb[5:7]}{rgb[3:5]}{rgb[1:3]}"


def parse_origin(text: str) -> tuple[float, float, float]:
    """``LAT,LON[,ALT]`` (degrees, metres AMSL) -> a geodetic origin; ValueError says what is wrong."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) not in (2, 3):
        raise ValueError(f"expected LAT,LON or LAT,LON,ALT, got {text!r}")
    try:
        lat, lon, *alt = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"expected numbers LAT,LON[,ALT], got {text!r}") from None
    height = alt[0] if alt else 0.0
    if not (math.isfinite(lat) and -90 <= lat <= 90 and math.isfinite(lon) and -180 <= lon <= 180
            and math.isfinite(height)):
        raise ValueError(f"latitude must lie in [-90, 90] and longitude in [-180, 180], got {text!r}")
    return lat, lon, height


def geo_export(report: LabelReport, origin: tuple[float, float, float] | None = None,
               names: dict[str, str] | None = None) -> GeoExport:
    """The report's flight paths (``label_logs(keep_path=True)``) as GeoJSON features, one per window.

    ``names``: how files are named in the properties (default: as labelled)."""
    import pymap3d

    out = GeoExport()
    confidence = _window_confidences(report)
    for veh in report.paths:
        where = veh.get("origin") or origin
        vid = f"{(names or {}).get(veh['file'], veh['file'])} sys {veh['system_id']}/{veh['component_id']}"
        if where is None:
            out.skipped.append(f"{vid}: no geodetic position in the log (give --origin LAT,LON[,ALT])")
            continue
        downs = veh.get("down")
        for i, (label, north, east) in enumerate(zip(veh["label"], veh["north"], veh["east"], strict=False)):
            north, east = np.asarray(north, float), np.asarray(east, float)
            down = np.asarray(downs[i], float) if downs is not None else np.zeros_like(north)
            ok = np.isfinite(north) & np.isfinite(east) & np.isfinite(down)
            if ok.sum() < 2:
                continue
            lat, lon, alt = pymap3d.ned2geodetic(north[ok], east[ok], down[ok], *where)
            coords = [[round(float(a), 7), round(float(b), 7), round(float(c), 1)] for a, b, c in zip(lon, lat, alt,
                                                                                                     strict=True)]
            t = veh["t"][i] if "t" in veh else []
            t0 = float(t[0]) if len(t) and math.isfinite(float(t[0])) else None
            conf = confidence.get((veh["file"], veh["system_id"], veh["component_id"], i))
            out.features.append({
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": coords},
                "properties": {"file": (names or {}).get(veh["file"], veh["file"]), "system_id": veh["system_id"],
                               "component_id": veh["component_id"], "window": i, "label": str(label),
                               "confidence": conf, "t_start": t0,
                               "colour": VERDICT_COLOURS.get(str(label), OTHER_COLOUR),
                               "origin": "log" if veh.get("origin") else "--origin"}})
    return out


def write_geo(report: LabelReport, geojson: str | None, kml: str | None,
              origin: tuple[float, float, float] | None = None) -> GeoExport:
    """Write the report's paths as GeoJSON and / or KML (atomically); files named as the table names them."""
    from mavclass.labelling.report import unique_suffixes
    from mavclass.outputs.atomic import write_text_atomic

    doc = geo_export(report, origin, names=unique_suffixes([str(f) for f in report.rows["file"]]))
    for path, text in ((geojson, doc.geojson), (kml, doc.kml)):
        if path:
            write_text_atomic(path, text())
    return doc


def _window_confidences(report: LabelReport) -> dict[tuple[Any, ...], float | None]:
    """(file, sys, comp, window) -> the window verdict's confidence (None when it has none)."""
    tl = report.timeline
    if tl is None or tl.empty:
        return {}
    out = {}
    for rec in tl[["file", "system_id", "component_id", "window", "confidence"]].itertuples(index=False):
        conf = rec.confidence
        out[(rec.file, int(rec.system_id), int(rec.component_id), int(rec.window))] = (
            float(conf) if isinstance(conf, float) and math.isfinite(conf) else None)
    return out


def window_colours(labels: Sequence[str]) -> list[str]:
    """The colour of each verdict, as the export draws it."""
    return [VERDICT_COLOURS.get(str(lab), OTHER_COLOUR) for lab in labels]
