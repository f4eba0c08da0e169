"""The schema refuses what DESIGN.md's episode contract forbids, and says what was wrong."""

from __future__ import annotations

import numpy as np
import pytest

from dpl_data.errors import SchemaError
from dpl_data.schema import coerce_frame, normalize_attributes, spec_for, validate_stream


def test_known_streams_have_contract_dtypes_and_units():
    assert spec_for("time").dtype == np.float64
    assert spec_for("obs/joints").unit == "rad"
    assert spec_for("obs/ee_pos").width == 3
    assert spec_for("obs/gripper").width == 1
    assert spec_for("obs/images/left").dtype == np.uint8


def test_unknown_stream_names_the_valid_choices():
    with pytest.raises(SchemaError, match="obs/joints"):
        spec_for("obs/joint")


@pytest.mark.parametrize("camera", ["../x", "a b", ""])
def test_camera_names_are_plain(camera):
    with pytest.raises(SchemaError):
        spec_for(f"obs/images/{camera}")


def test_frames_are_cast_to_float32_and_checked_finite():
    frame = coerce_frame("obs/joints", [0.1, 0.2])
    assert frame.dtype == np.float32 and frame.shape == (2,)
    with pytest.raises(SchemaError, match="NaN"):
        coerce_frame("obs/joints", [0.1, np.nan])
    with pytest.raises(SchemaError, match="NaN"):
        coerce_frame("obs/ee_pos", [0.1, np.inf, 0.0])


def test_fixed_widths_are_enforced():
    with pytest.raises(SchemaError, match="width 3"):
        coerce_frame("obs/ee_pos", [0.0, 1.0])


def test_images_must_be_uint8_rgb():
    with pytest.raises(SchemaError, match="uint8"):
        coerce_frame("obs/images/left", np.zeros((8, 8, 3), np.float32))
    with pytest.raises(SchemaError, match=r"\(H, W, 3\)"):
        coerce_frame("obs/images/left", np.zeros((8, 8), np.uint8))


def test_stored_streams_need_the_exact_dtype_and_length():
    with pytest.raises(SchemaError, match="dtype float64"):
        validate_stream("obs/joints", np.zeros((5, 3)))
    with pytest.raises(SchemaError, match="4 frames, but time has 5"):
        validate_stream("obs/joints", np.zeros((4, 3), np.float32), length=5)
    assert validate_stream("obs/joints", np.zeros((5, 3), np.float32), length=5).name == "obs/joints"


def test_attributes_get_defaults_and_types():
    attrs = normalize_attributes({"task": "towel", "rate_hz": 10, "created": "2026-01-01T00:00:00+00:00"})
    assert attrs["speed"] == 1.0 and attrs["success"] is False and attrs["dpl_format"] == 1
    assert isinstance(attrs["rate_hz"], float)
    with pytest.raises(SchemaError, match="required"):
        normalize_attributes({"task": "towel", "created": "x"})
    with pytest.raises(SchemaError, match="unknown episode attribute"):
        normalize_attributes({"task": "t", "rate_hz": 1, "created": "x", "colour": 1})
    with pytest.raises(SchemaError, match="rate_hz"):
        normalize_attributes({"task": "t", "rate_hz": 0, "created": "x"})
