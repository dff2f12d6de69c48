"""The straight path's frame loop for the canonical operator
(models/simulate/line.py) against the generic tick loop it replaces
(models/simulate/core.py ``_run_path``, selected with
``models.simulate.run._FAST_LINE = False``): bitwise equal, as the frame
loop of the displayed operator (tests/test_simulate.py)."""

import importlib

import numpy as np
import pytest

from models.simulate import simulate
from models.tasks import LinePath
from models.users import HumanModel

_sim = importlib.import_module("models.simulate.run")
_T = 1 / 300

_CASES = {
    "validation round": dict(k_d=np.linspace(0.1, 0.3, 12), initial_error=1e-6,
                             duration=1.5),
    "latency, long delay, gains, partial last frame": dict(
        k_d=[0.1, 0.2], initial_error=1e-6, duration=1.01, sensor_latency=1 / 30,
        human_delay=0.25, human_gain=[[100.0], [1000.0]], c_tau=0.6),
    "no servo delay, delay of one frame": dict(
        k_d=[0.1, 0.25], initial_error=[1e-4, -1e-4], duration=1.0, servo_delay=0.0,
        human_delay=10 * _T),
    "two diverge at different frames": dict(
        k_d=[0.4, 0.6, 0.9], initial_error=1e-4, duration=3.0, divergence_bound=3e-4,
        servo_delay=3 * _T, human_gain=3000.0),
    "all diverge (early stop)": dict(
        k_d=[0.6, 0.9], initial_error=1e-4, duration=3.0, divergence_bound=3e-4,
        servo_delay=3 * _T, human_gain=3000.0),
    "end point reached": dict(k_d=0.08, initial_error=[1e-3, -1e-3],
                              c=[0.004, 0.008], path=LinePath(length=0.01)),
    "stride of two frames": dict(k_d=0.1, initial_error=1e-4, duration=0.5,
                                 record_stride=20),
}


@pytest.mark.parametrize("name", list(_CASES))
def test_line_loop_is_bitwise_the_generic_loop(monkeypatch, name):
    calls = []
    lean = _sim._run_line_true

    def spy(*a, **k):
        calls.append(1)
        return lean(*a, **k)

    monkeypatch.setattr(_sim, "_run_line_true", spy)
    fast = simulate("path", "human", canonical=True, progress=False, **_CASES[name])
    monkeypatch.setattr(_sim, "_FAST_LINE", False)
    ref = simulate("path", "human", canonical=True, progress=False, **_CASES[name])
    assert calls == [1]  # the frame loop ran, the reference did not
    for attr in ("time", "states", "tool", "forces", "errors", "diverged",
                 "divergence_time", "along"):
        np.testing.assert_array_equal(getattr(fast, attr), getattr(ref, attr),
                                      err_msg=attr)
    for key in ref.metrics:
        np.testing.assert_array_equal(fast.metrics[key], ref.metrics[key], err_msg=key)
    assert fast.options["n_ticks"] == ref.options["n_ticks"]
    # the case's scenario happened
    if name.startswith("two diverge"):
        assert list(ref.diverged) == [False, True, True]
        assert ref.divergence_time[1] != ref.divergence_time[2]
    if name.startswith("all diverge"):
        assert ref.diverged.all() and ref.options["n_ticks"] < 900
    if name == "end point reached":
        assert np.all(ref.metrics["completed"])


@pytest.mark.parametrize("kw", [
    dict(canonical=True, human_delay=3 * _T),                 # delay under a frame
    dict(canonical=True, path="sine"),                        # a curved path
    dict(canonical=True, sensor_noise=1e-6),
    dict(canonical=True, human=HumanModel.canonical().with_arm()),
    dict(canonical=True, velocity_lag=0.01),
    dict(canonical=True, force_filter_hz=5.0),
    dict(canonical=True, record_stride=3),
])
def test_other_configurations_take_the_generic_loop(monkeypatch, kw):
    calls = []
    monkeypatch.setattr(_sim, "_run_line_true", lambda *a, **k: calls.append(1))
    r = simulate("path", "human", progress=False, duration=0.2, **kw)
    assert calls == [] and r.errors.shape[0] > 1
