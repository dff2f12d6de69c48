"""Every bad keyword of the plant contract raises as specified."""

import numpy as np
import pytest

from models.params import paper_design
from symbolic import (
    characteristic_coefficients,
    closed_loop,
    fixture_loop,
    plant_arrays,
    structure_of,
)

FUNCS = [closed_loop, fixture_loop, plant_arrays, characteristic_coefficients]


def _base(task="path", user="human"):
    return paper_design(task, user)


# (keyword, bad value, substrings the message must contain)
BAD = [
    ("c", 0.0, ["c=0", "(0, inf)"]),
    ("c", -1.0, ["c=-1", "(0, inf)"]),
    ("c", np.nan, ["c=nan"]),
    ("c_tau", 1.3, ["c_tau=1.3", "[0, 1]"]),
    ("c_tau", -0.1, ["c_tau=-0.1", "[0, 1]"]),
    ("k_d", 1.0, ["k_d=1", "[0, 1)"]),
    ("k_d", -0.01, ["k_d=-0.01", "[0, 1)"]),
    ("k_d", np.inf, ["k_d=inf"]),
    ("force", 0.0, ["force=0", "(0, inf)"]),
    ("force", -2.0, ["force=-2"]),
    ("human_gain", -1.0, ["human_gain=-1", "[0, inf)"]),
    ("error_scale", 0.0, ["error_scale=0", "(0, inf)"]),
    ("error_scale", np.nan, ["error_scale=nan"]),
    ("servo_period", 0.0, ["servo_period=0", "(0, inf)"]),
    ("servo_period", -1e-3, ["servo_period=-0.001"]),
    ("servo_period", np.inf, ["servo_period=inf", "finite"]),
    ("servo_delay", -1 / 300, ["servo_delay", "[0, inf)"]),
    ("servo_delay", 1.5 / 300, ["servo_delay=0.005", "whole multiple",
                                "servo_period"]),
    ("sensor_period", 1.5 / 300, ["sensor_period=0.005", "whole multiple"]),
    ("sensor_period", 0.5 / 300, ["sensor_period", "servo_period"]),
    ("sensor_period", 0.0, ["sensor_period=0", "(0, inf)"]),
    ("sensor_latency", 0.5 / 30, ["sensor_latency", "whole multiple",
                                  "sensor_period"]),
    ("sensor_latency", -1 / 30, ["sensor_latency", "[0, inf)"]),
    ("human_delay", 0.1501, ["human_delay=0.1501", "whole multiple"]),
    ("human_delay", -0.1, ["human_delay", "[0, inf)"]),
    ("human_delay", np.nan, ["human_delay=nan", "finite"]),
    ("c", "big", ["c='big'"]),
    ("k_d", True, ["k_d=True"]),
]


@pytest.mark.parametrize("func", FUNCS, ids=lambda f: f.__name__)
@pytest.mark.parametrize("key,value,parts", BAD,
                         ids=[f"{k}={v!r}" for k, v, _ in BAD])
def test_bad_values_raise_value_error(func, key, value, parts):
    kw = _base()
    kw[key] = value
    with pytest.raises(ValueError) as info:
        func("path", "human", **kw)
    msg = str(info.value)
    for part in parts:
        assert part in msg, msg


@pytest.mark.parametrize("func", FUNCS, ids=lambda f: f.__name__)
def test_unknown_keyword_is_type_error(func):
    kw = _base()
    kw["kd"] = 0.1  # misspelled
    with pytest.raises(TypeError, match="kd"):
        func("path", "human", **kw)


@pytest.mark.parametrize("func", FUNCS, ids=lambda f: f.__name__)
def test_missing_keyword_is_type_error(func):
    kw = _base()
    del kw["force"]
    with pytest.raises(TypeError, match="force"):
        func("path", "human", **kw)


@pytest.mark.parametrize("func", FUNCS, ids=lambda f: f.__name__)
@pytest.mark.parametrize("task,user,msg", [("banana", "human", "task='banana'"),
                                           ("path", "robot", "user='robot'")])
def test_unknown_task_or_user(func, task, user, msg):
    with pytest.raises(ValueError, match=msg):
        func(task, user, **_base())


@pytest.mark.parametrize("func", FUNCS, ids=lambda f: f.__name__)
@pytest.mark.parametrize("key,value", [("human_gain", 1.0),
                                       ("human_delay", 0.15)])
def test_human_keywords_with_perfect_user(func, key, value):
    kw = _base("path", "perfect")
    kw[key] = value
    with pytest.raises(ValueError, match="perfect") as info:
        func("path", "perfect", **kw)
    assert key in str(info.value)


@pytest.mark.parametrize("key", ["servo_period", "servo_delay", "sensor_period",
                                 "sensor_latency", "human_delay"])
def test_timing_keywords_must_be_scalars(key):
    kw = _base()
    kw[key] = np.array([kw[key] or 1 / 300, 2 / 300])
    with pytest.raises(ValueError, match=key) as info:
        plant_arrays("path", "human", **kw)
    assert "scalar" in str(info.value)


@pytest.mark.parametrize("func", [closed_loop, fixture_loop],
                         ids=lambda f: f.__name__)
def test_statespace_needs_scalar_parameters(func):
    kw = _base()
    kw["k_d"] = np.array([0.05, 0.08])
    with pytest.raises(ValueError, match="plant_arrays"):
        func("path", "human", **kw)


def test_bad_kind_and_method():
    with pytest.raises(ValueError, match="kind='open'"):
        plant_arrays("path", "human", kind="open", **_base())
    with pytest.raises(ValueError, match="method='qr'"):
        characteristic_coefficients("path", "human", method="qr", **_base())
    # the lifted human loop (N = 10) has a closed form: equal to det(zI - A)
    # interpolated at the roots of unity (independent of the closed form)
    cs = characteristic_coefficients("path", "human", method="structure", **_base())
    cd = characteristic_coefficients("path", "human", method="det", **_base())
    np.testing.assert_allclose(cs, cd, rtol=0, atol=1e-13)


def test_array_shapes_that_do_not_broadcast():
    kw = _base()
    kw["k_d"] = np.zeros(3) + 0.05
    kw["c_tau"] = np.zeros(4) + 0.3
    with pytest.raises(ValueError, match="broadcast"):
        plant_arrays("path", "human", **kw)


def test_array_with_one_bad_entry_names_it():
    kw = _base()
    kw["c_tau"] = np.array([0.1, 0.2, 1.5])
    with pytest.raises(ValueError, match=r"c_tau=1\.5 is outside \[0, 1\]"):
        plant_arrays("path", "human", **kw)


def test_whole_multiple_tolerance_accepts_float_rounding():
    """1/30 / (1/300) = 10.000000000000002: accepted as 10 (rel. tol 1e-9)."""
    st = structure_of(servo_period=1 / 300, sensor_period=1 / 30,
                      sensor_latency=1 / 30, human_delay=0.15,
                      servo_delay=1 / 300)
    assert st.as_dict() == dict(servo_delay_ticks=1, sensor_ticks=10,
                                latency_frames=1, human_delay_ticks=45)
    # just outside the tolerance
    with pytest.raises(ValueError, match="human_delay"):
        structure_of(servo_period=1 / 300, human_delay=0.15 * (1 + 1e-8))
    structure_of(servo_period=1 / 300, human_delay=0.15 * (1 + 1e-10))
