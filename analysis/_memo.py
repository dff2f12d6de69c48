"""Stable sets shared within one design search.

A design (:func:`analysis.recommend_kd`, :func:`analysis.boxdesign.robust_recommend_kd`,
:func:`analysis.controller_design.recommend_controller`) asks
:func:`analysis.margins` for the margins of one operator at one force at many
``k_d``, and every call computed that operator's exact stable ``k_d`` set anew
(the set does not depend on ``k_d``); a controller design's scan and its full
designs ask for the gain-margin sets of the same settings again.  Inside
:func:`design_scope` (opened by those three functions; the outermost scope
holds the results, until it closes) the calls made through :func:`shared`
keep their result by their exact arguments: a second call with the same
arguments returns the first call's object, which is what the call computes
again (the functions are deterministic, and nothing they read changes
within one design).  Outside a scope :func:`shared` just calls.

The callers only read the result and never hand it on (the sets stay inside
the margins and the gain-margin pieces computed from them), and they mute
the set's ``StabilityWarning`` already: a warning of another category is
not repeated for a kept result.  Arguments are compared by type and
``repr`` (floats exactly, ``-0.0`` apart from ``0.0``), in their order
(the order of an operator box's axes is the branch and bound's); a call
with any other argument (a fixture object, a callable) is not kept, and an
exception is not kept.  :func:`shared_on` keeps a call whose first argument
is an object without such a key (a fixture) by that object's identity: the
same object, not an equal one (the kept entry holds the object, so its
identity is not reused while the scope is open).
"""

from __future__ import annotations

import contextlib
import contextvars
import functools

import numpy as np

__all__ = []

_SCOPE = contextvars.ContextVar("vfstab_design_scope", default=None)

_SCALARS = (bool, int, float, str, np.bool_, np.integer, np.floating)


@contextlib.contextmanager
def design_scope():
    """Keep :func:`shared` results until the outermost scope closes."""
    if _SCOPE.get() is not None:
        yield
        return
    token = _SCOPE.set({})
    try:
        yield
    finally:
        _SCOPE.reset(token)


def in_design_scope(func):
    """Decorator: ``func`` runs inside :func:`design_scope`."""
    @functools.wraps(func)
    def run(*args, **kwargs):
        with design_scope():
            return func(*args, **kwargs)
    return run


def _key(obj):
    """A hashable exact key of ``obj``, or None when it has none here."""
    if obj is None:
        return ("None",)
    t = type(obj)
    if isinstance(obj, _SCALARS):
        return (t.__module__, t.__qualname__, repr(obj))
    if t is tuple or t is list:
        parts = tuple(_key(x) for x in obj)
        return None if any(p is None for p in parts) else (t.__name__, parts)
    if t is dict:
        parts = tuple((_key(k), _key(v)) for k, v in obj.items())
        return None if any(p is None for kv in parts for p in kv) else ("dict", parts)
    return None


def shared_on(func, obj, *args, **kwargs):
    """``func(obj, *args, **kwargs)``: :func:`shared`, with ``obj`` compared by
    its key when it has one (a task name) and otherwise by identity (a
    fixture object: the same object within the scope; an equal copy is
    computed again).  The object itself is kept beside the result."""
    cache = _SCOPE.get()
    if cache is None:
        return func(obj, *args, **kwargs)
    key = _key((args, kwargs))
    if key is None:
        return func(obj, *args, **kwargs)
    okey = _key(obj)
    key = (func, ("key", okey) if okey is not None else ("id", id(obj)), key)
    if key not in cache:
        cache[key] = (obj, func(obj, *args, **kwargs))
    return cache[key][1]


def shared(func, *args, **kwargs):
    """``func(*args, **kwargs)``; inside a design scope, once per arguments."""
    cache = _SCOPE.get()
    if cache is None:
        return func(*args, **kwargs)
    key = _key((args, kwargs))
    if key is None:
        return func(*args, **kwargs)
    key = (func, key)
    if key not in cache:
        cache[key] = func(*args, **kwargs)
    return cache[key]
