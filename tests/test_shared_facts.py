"""Facts both sides of the boundary hold: the simulator writes them, the tool reads them.

``sim`` imports nothing from ``mavclass`` (tests/test_boundaries.py), so the class names, MAV_TYPEs,
firmware and frame strings and the state layout live once on each side; this test is where the
two copies meet, so a change on one side fails here rather than in a mislabelled log.
"""

from __future__ import annotations

from pathlib import Path

from mavclass.model.modelfile import load_model
from mavclass.telemetry.declared import MAV_TYPE_CLASS, combine_kinds, declared_class, firmware_kind
from mavclass.telemetry.state import ATTITUDE, N_STATE, POSITION, RATES, STATE_NAMES, VELOCITY
from sim.airframes import CLASS_NAMES, MAV_TYPES
from sim.mavlink.dataflash_writer import KINDS, VARIANTS


def test_class_names_and_mav_types_agree() -> None:
    for name in CLASS_NAMES:
        assert MAV_TYPE_CLASS[MAV_TYPES[name]] == name  # what the simulator declares, the reader names
        assert declared_class(MAV_TYPES[name]) == name
    assert set(MAV_TYPE_CLASS.values()) == set(CLASS_NAMES)
    import mavclass

    models = sorted((Path(mavclass.__file__).parent / "models").glob("*.pt"))
    assert len(models) >= 2
    for model in models:  # the shipped models classify into the simulator's classes, in its order
        assert tuple(load_model(model).class_names) == CLASS_NAMES, model.name


def test_the_dataflash_writers_firmware_and_frame_texts_read_back_as_their_class() -> None:
    for variant in VARIANTS.values():
        for kind, (family, frame) in KINDS.items():
            texts = [variant.firmware[family]] + ([frame] if frame else [])
            assert combine_kinds([k for k in map(firmware_kind, texts) if k]) == kind, (variant.name, texts)


def test_the_state_layout_is_one_layout() -> None:
    import sim.state as sim_state

    assert tuple(sim_state.STATE_NAMES) == STATE_NAMES and N_STATE == 12
    named = {n: i for i, n in enumerate(STATE_NAMES)}
    for part, names in ((POSITION, "x y z"), (VELOCITY, "vx vy vz"), (ATTITUDE, "roll pitch yaw"),
                        (RATES, "p q r")):
        assert [named[n] for n in names.split()] == list(range(N_STATE))[part]
