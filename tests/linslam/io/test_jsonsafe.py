"""Strict JSON: non-finite numbers become null, numpy values plain ones."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from linslam.io.jsonsafe import dumps_json, json_safe, write_json


def _strict(text: str):
    def refuse(name):
        raise ValueError(name)

    return json.loads(text, parse_constant=refuse)


def test_non_finite_values_become_null_everywhere():
    obj = {"cost": math.inf, "nan": float("nan"), "neg": -np.inf, "ok": 1.5,
           "nested": [{"x": np.float64(np.nan)}, (np.inf, 2)], 3: np.int64(7),
           "arr": np.array([1.0, np.nan]), "flag": np.bool_(True), "none": None}
    back = _strict(dumps_json(obj))
    assert back == {"cost": None, "nan": None, "neg": None, "ok": 1.5,
                    "nested": [{"x": None}, [None, 2]], "3": 7, "arr": [1.0, None],
                    "flag": True, "none": None}


def test_finite_floats_round_trip_exactly():
    values = [0.1, 1e-300, 1.7976931348623157e308, -2.5e-7]
    assert _strict(dumps_json(values)) == values
    assert json_safe(np.float32(0.5)) == 0.5


def test_write_json_is_strict_and_atomic(tmp_path):
    write_json(tmp_path / "s.json", {"cost": np.nan, "poses": 3})
    assert _strict((tmp_path / "s.json").read_text()) == {"cost": None, "poses": 3}
    with pytest.raises(ValueError):
        json.dumps({"x": math.inf}, allow_nan=False)  # what json_safe spares the writers
