"""The one registry of methods: register an object, and the grid, tables, figures and CLI see it.

Example
-------
>>> from driftlib.methods import get_method, method_names
>>> get_method("cl").label
'CL (RR + adaptive)'
>>> method_names()[:4]
('baseline', 'tl', 'rr_no_adaptive', 'cl')
>>> resolve("tl, cl")
('tl', 'cl')
>>> resolve("tl,magic")
Traceback (most recent call last):
...
ValueError: unknown method 'magic'; expected 'all' or a comma-separated list of: baseline, tl, rr_no_adaptive, cl, finetune, joint, rezero, linear_recal, ot_map, ewc, driftlib, driftlib_no_routing, driftlib_no_experts, driftlib_no_naive_base, driftlib_no_warm_start, driftlib_dynamic_only, driftlib_label_free
"""
from __future__ import annotations

import re

__all__ = ["register", "unregister", "get_method", "method_names", "registered", "resolve",
           "method_label", "method_color"]

_REGISTRY: dict = {}


def register(method, *, replace: bool = False):
    """Add ``method`` (an object with ``name``, ``label``, ``color``, ``run``) to the registry.

    Its name must be a lower-case identifier not registered yet (unless
    ``replace``); its class must have a docstring saying what it does and
    where it comes from. Returns the method, so it can be used as
    ``METHOD = register(MyMethod())``.
    """
    name = getattr(method, "name", None)
    if not isinstance(name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise ValueError(f"a method's name must be a lower-case identifier, got {name!r}")
    if name in _REGISTRY and not replace:
        raise ValueError(f"method {name!r} is already registered; pass replace=True to replace it")
    for attribute in ("label", "color", "source"):
        if not isinstance(getattr(method, attribute, None), str) or not getattr(method, attribute):
            raise ValueError(f"method {name!r} needs a non-empty string attribute {attribute!r}")
    if not (type(method).__doc__ or "").strip():
        raise ValueError(f"method {name!r}: its class needs a docstring (what it does, its source)")
    if not callable(getattr(method, "run", None)) or \
            not callable(getattr(method, "labelled_samples_per_session", None)):
        raise ValueError(f"method {name!r} needs run() and labelled_samples_per_session()")
    _REGISTRY[name] = method
    return method


def unregister(name: str) -> None:
    """Remove a method (tests register toy methods and take them out again)."""
    _REGISTRY.pop(name, None)


def get_method(name: str):
    """The registered method called ``name``."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; expected one of: {', '.join(_REGISTRY)}") from None


def method_names() -> tuple:
    """Names of every registered method, in registration order (the paper's four first)."""
    return tuple(_REGISTRY)


def registered() -> tuple:
    """Every registered method object, in registration order."""
    return tuple(_REGISTRY.values())


def resolve(spec) -> tuple:
    """Method names from ``"all"``, a comma-separated string or an iterable of names."""
    names = [s.strip() for s in spec.split(",")] if isinstance(spec, str) else [str(s) for s in spec]
    names = [n for n in names if n]
    if names == ["all"]:
        return method_names()
    if not names:
        raise ValueError("no method given; expected 'all' or a comma-separated list of: "
                         + ", ".join(_REGISTRY))
    for n in names:
        if n not in _REGISTRY:
            raise ValueError(f"unknown method {n!r}; expected 'all' or a comma-separated list of: "
                             + ", ".join(_REGISTRY))
    return tuple(dict.fromkeys(names))


def method_label(name: str) -> str:
    """The label of a method in tables and legends (the name itself when unregistered)."""
    m = _REGISTRY.get(name)
    return m.label if m is not None else {"random_init": "random init"}.get(name, name)


def method_color(name: str) -> str:
    m = _REGISTRY.get(name)
    return m.color if m is not None else "gray"
