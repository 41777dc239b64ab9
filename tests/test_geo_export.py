"""``label --geojson / --kml``: the labelled flight paths on the globe, a line per window coloured by its
verdict (issue 22 item 21)."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from mavclass.cli.main import cli
from mavclass.labelling.geo_export import VERDICT_COLOURS, geo_export, parse_origin
from mavclass.labelling.one_log import _geodetic_origin
from mavclass.labelling.report import LabelReport

LOGS = Path(__file__).resolve().parents[1] / "logs"
KML = "{http://www.opengis.net/kml/2.2}"


def _report(origin) -> LabelReport:
    north = np.array([[0.0, 100.0, 200.0], [200.0, 300.0, 400.0]])
    path = {"file": "/d/a.tlog", "system_id": 1, "component_id": 1, "label": ["fixed-wing", "rotorcraft"],
            "t": [np.array([0.0, 5.0, 10.0]), np.array([5.0, 10.0, 15.0])], "north": north,
            "east": np.zeros_like(north), "down": -50.0 * np.ones_like(north), "origin": origin}
    timeline = pd.DataFrame([{"file": "/d/a.tlog", "system_id": 1, "component_id": 1, "window": w,
                              "confidence": c} for w, c in ((0, 0.99), (1, math.nan))])
    return LabelReport(pd.DataFrame([{"file": "/d/a.tlog"}]), timeline, ["quadcopter", "fixed-wing", "helicopter"],
                       [path])


def test_a_path_goes_on_the_globe_about_the_logs_origin_coloured_by_verdict():
    doc = geo_export(_report((47.0, 8.0, 400.0)))
    assert doc.skipped == [] and len(doc.features) == 2
    first, second = doc.features
    lon, lat, alt = first["geometry"]["coordinates"][-1]
    assert lat == pytest.approx(47.0 + 200.0 / 111_200, abs=2e-4) and lon == pytest.approx(8.0, abs=1e-6)
    assert alt == pytest.approx(450.0, abs=0.5)  # 50 m above the origin (down is negative)
    assert first["properties"]["colour"] == VERDICT_COLOURS["fixed-wing"] and first["properties"]["confidence"] == 0.99
    assert second["properties"]["label"] == "rotorcraft" and second["properties"]["confidence"] is None
    parsed = json.loads(doc.geojson())
    assert parsed["type"] == "FeatureCollection" and len(parsed["features"]) == 2
    root = ET.fromstring(doc.kml())
    marks = root.findall(f".//{KML}Placemark")
    assert [m.find(f"{KML}name").text for m in marks] == ["fixed-wing 0.99", "rotorcraft"]
    assert len(root.findall(f".//{KML}Style")) == 2


def test_a_path_without_a_geodetic_origin_needs_one_and_says_so():
    doc = geo_export(_report(None))
    assert doc.features == [] and len(doc.skipped) == 1 and "--origin" in doc.skipped[0]
    placed = geo_export(_report(None), origin=(-33.9, 151.2, 10.0))
    assert len(placed.features) == 2 and placed.features[0]["properties"]["origin"] == "--origin"


def test_only_positions_made_from_fixes_carry_their_origin():
    fix = (47.0, 8.0, 400.0)
    assert _geodetic_origin(SimpleNamespace(origin=fix, position_source="GLOBAL_POSITION_INT")) == fix
    assert _geodetic_origin(SimpleNamespace(origin=fix, position_source="LOCAL_POSITION_NED")) is None  # EKF frame


@pytest.mark.parametrize("bad", ["47", "a,b", "95,8", "47,200,0", "1,2,3,4", "nan,1"])
def test_parse_origin_refuses_what_is_not_a_place(bad):
    with pytest.raises(ValueError):
        parse_origin(bad)


@pytest.mark.skipif(not (LOGS / "fixed-wing.tlog").exists(), reason="sample logs not generated")
def test_label_writes_geojson_and_kml_a_line_per_window(tmp_path):
    gj, kml, tl = tmp_path / "f.geojson", tmp_path / "f.kml", tmp_path / "t.csv"
    res = CliRunner().invoke(cli, ["label", str(LOGS / "fixed-wing.tlog"), "--geojson", str(gj), "--kml", str(kml),
                                   "--origin", "47.4,8.5,500", "--timeline", str(tl), "--format", "csv"])
    assert res.exit_code == 0, res.output
    features = json.loads(gj.read_text())["features"]
    timeline = pd.read_csv(tl)
    assert len(features) == len(timeline) > 0
    assert [f["properties"]["label"] for f in features] == list(timeline["label"])
    lon, lat, _ = features[0]["geometry"]["coordinates"][0]
    assert abs(lat - 47.4) < 0.1 and abs(lon - 8.5) < 0.1
    assert len(ET.parse(kml).getroot().findall(f".//{KML}Placemark")) == len(features)
    res = CliRunner().invoke(cli, ["label", str(LOGS / "fixed-wing.tlog"), "--geojson", str(gj), "--origin", "95,8"])
    assert res.exit_code == 2 and "latitude" in res.output
    res = CliRunner().invoke(cli, ["label", str(LOGS / "fixed-wing.tlog"), "--geojson", str(gj)])
    assert res.exit_code == 0 and "not on the map" in res.stderr and "--origin" in res.stderr
