"""Expensive results that several test files compute with the same arguments,
computed once per process.

``once(func, *args, **kwargs)`` is ``func(*args, **kwargs)``; a second call
with the same arguments (after the function's defaults are filled in, compared
by ``repr``: floats exactly) returns the first call's object.  The callers
only read it: nothing may be modified.  An exception is not kept (the next
call computes again).

Under ``pytest -n 2`` each worker has its own results: the tests that share
one carry the same ``pytest.mark.xdist_group`` (``-n`` alone runs as
``--dist loadgroup``, tests/conftest.py), so they run on one worker.
"""

import inspect

_RESULTS = {}


def once(func, *args, **kwargs):
    """``func(*args, **kwargs)``, once per process for the same arguments."""
    bound = inspect.signature(func).bind(*args, **kwargs)
    bound.apply_defaults()
    key = (func.__module__, func.__qualname__, repr(bound.arguments))
    if key not in _RESULTS:
        _RESULTS[key] = func(*args, **kwargs)
    return _RESULTS[key]
