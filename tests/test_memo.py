"""Results shared within one design search (analysis._memo).

References: call counts of a counting function; the same margins computed
outside any scope (each call its own computation).
"""

import inspect

import numpy as np
import pytest

from analysis import _memo, margins
from analysis.boxdesign import robust_recommend_kd
from analysis.controller_design import recommend_controller
from analysis.design import recommend_kd


def test_keys_are_exact_typed_and_ordered():
    k = _memo._key
    x = 0.1
    assert k(x) == k(0.1) and k(x) != k(np.nextafter(x, 1.0))
    assert k(0.0) != k(-0.0)
    assert len({k(1), k(1.0), k(True), k(np.float64(1.0)), k("1")}) == 5
    assert k({"a": 1.0, "b": 2.0}) != k({"b": 2.0, "a": 1.0})   # a box's axis order
    assert k((1.0, 2.0)) != k([1.0, 2.0])
    assert k(((0.5, 1.0), {"arm_mass": (0.5, 1.0)})) is not None
    # no key: not kept
    for obj in (object(), np.zeros(2), lambda: 0, (1.0, object()), {"f": np.ones(1)}):
        assert k(obj) is None


def test_shared_once_per_arguments_inside_the_outermost_scope():
    calls = []

    def f(*args, **kwargs):
        calls.append((args, kwargs))
        return [len(calls)]

    assert _memo.shared(f, 1.0) == [1] and _memo.shared(f, 1.0) == [2]   # no scope
    with _memo.design_scope():
        a = _memo.shared(f, 1.0, x=2.0)
        with _memo.design_scope():   # nested: the outer scope's results
            assert _memo.shared(f, 1.0, x=2.0) is a
        assert _memo.shared(f, 1.0, x=2.0) is a
        assert _memo.shared(f, 1.0, x=-2.0) is not a
        assert _memo.shared(f, object()) == [5] and _memo.shared(f, object()) == [6]
    assert len(calls) == 6
    assert _memo.shared(f, 1.0, x=2.0) == [7]   # closed: computed again


def test_shared_on_keeps_an_object_by_identity():
    # reference: call counts; a fixture object has no key, so the same
    # object (not an equal one) shares, and a name shares by its key
    calls = []

    def f(obj, v):
        calls.append((obj, v))
        return [len(calls)]

    class Fx:
        pass

    a, b = Fx(), Fx()
    assert _memo.shared_on(f, a, 1.0) == [1] and _memo.shared_on(f, a, 1.0) == [2]  # no scope
    with _memo.design_scope():
        r = _memo.shared_on(f, a, 1.0)
        assert _memo.shared_on(f, a, 1.0) is r and r == [3]
        assert _memo.shared_on(f, b, 1.0) == [4]     # another object: computed
        assert _memo.shared_on(f, a, 2.0) == [5]
        assert _memo.shared_on(f, "tube", 1.0) is _memo.shared_on(f, "tube", 1.0)
        assert _memo.shared_on(f, a, np.ones(1)) == [7]   # no key: not kept
        assert _memo.shared_on(f, a, np.ones(1)) == [8]
    assert _memo.shared_on(f, a, 1.0) == [9]   # closed: computed again


def test_an_exception_is_not_kept():
    calls = []

    def f(v):
        calls.append(v)
        if len(calls) == 1:
            raise ValueError("first")
        return v

    with _memo.design_scope():
        with pytest.raises(ValueError, match="first"):
            _memo.shared(f, 3.0)
        assert _memo.shared(f, 3.0) == 3.0 and _memo.shared(f, 3.0) == 3.0
    assert calls == [3.0, 3.0]


def test_design_functions_keep_their_signatures():
    for func in (recommend_kd, robust_recommend_kd, recommend_controller):
        params = inspect.signature(func).parameters
        assert "force_range" in params and "min_gain_margin" in params
        assert func.__doc__ and func.__wrapped__.__name__ == func.__name__


def test_margins_in_a_scope_equal_margins_outside():
    # two k_d at one force take one stable set; another force has its own
    kw = dict(sensor_period=1 / 300, sensor_latency=1 / 300)
    runs = ((0.05, 1.0), (0.08, 1.0), (0.05, 4.0))
    outside = [margins("path", "perfect", k_d=kd, force=F, python_control=False, **kw)
               for kd, F in runs]
    with _memo.design_scope():
        inside = [margins("path", "perfect", k_d=kd, force=F, python_control=False, **kw)
                  for kd, F in runs]
        assert len(_memo._SCOPE.get()) == 2
    assert [repr(m) for m in inside] == [repr(m) for m in outside]
    assert outside[0].kd_max != outside[2].kd_max   # the forces' sets differ
