"""Every public module, class and function of ``flapcfd`` and ``derivs`` has a
docstring (the meta-test of python-control).

Public: a module whose dotted name has no part starting with ``_``; in it the
names of ``__all__`` where the module defines one, else the names not
starting with ``_`` of the classes and functions defined in that module (not
imported into it); and the public methods and properties a public class
defines itself.  Numba-compiled functions count as functions (their Python
function's docstring).  A dataclass without a docstring gets a generated one
(its signature), which does not count.

Every parameter a numpydoc ``Parameters`` section documents exists in the
signature of the function (of the constructor, for a class), so the
documentation cannot go on describing a parameter that was renamed or
removed.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import sys
import types
from typing import Any

import pytest

PACKAGES = ("flapcfd", "derivs")


def _public_modules() -> list[str]:
    names = []
    for pkg in PACKAGES:
        names.append(pkg)
        path = importlib.import_module(pkg).__path__
        names += [m.name for m in pkgutil.walk_packages(path, pkg + ".")]
    return [n for n in names if not any(part.startswith("_") for part in n.split("."))]


def _is_function(obj: Any) -> bool:
    return inspect.isfunction(obj) or inspect.isfunction(getattr(obj, "py_func", None))


def _doc(obj: Any) -> str:
    """The object's own docstring ('' if none): never one inherited or generated."""
    if inspect.isfunction(getattr(obj, "py_func", None)):  # numba dispatcher
        obj = obj.py_func
    if isinstance(obj, (classmethod, staticmethod)):
        obj = obj.__func__
    doc = (obj.__doc__ or "").strip()
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj):
        generated = obj.__name__ + str(inspect.signature(obj)).replace(" -> None", "")
        if doc == generated:
            return ""
    return doc


def _undocumented(module: types.ModuleType) -> list[str]:
    """Public names of ``module`` (see the module docstring) without a docstring."""
    missing = [] if _doc(module) else ["<module>"]
    names = getattr(module, "__all__", None)
    if names is None:
        names = [n for n, obj in vars(module).items() if not n.startswith("_")
                 and getattr(obj, "__module__", None) == module.__name__]
    for name in names:
        obj = getattr(module, name)
        if not (inspect.isclass(obj) or _is_function(obj)):
            continue  # constants have no docstrings of their own
        if not _doc(obj):
            missing.append(name)
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, (property, classmethod, staticmethod)) or _is_function(
                        member):
                    if not _doc(member):
                        missing.append(f"{name}.{attr}")
    return missing


def _documented_parameters(doc: str) -> list[str]:
    """The names a numpydoc ``Parameters`` section lists (``a, b : float``
    lists two)."""
    lines = inspect.cleandoc(doc).splitlines()
    out: list[str] = []

    def heading(i: int) -> bool:
        under = lines[i + 1].strip() if i + 1 < len(lines) else ""
        return bool(lines[i].strip()) and len(under) >= 3 and set(under) == {"-"}

    i = 0
    while i < len(lines):
        if heading(i) and lines[i].strip() == "Parameters":
            i += 2
            while i < len(lines) and not heading(i):
                line = lines[i]
                if line.strip() and not line.startswith(" "):
                    names = line.split(" : ")[0].rstrip(":")
                    out += [n.strip().lstrip("*") for n in names.split(",") if n.strip()]
                i += 1
            continue
        i += 1
    return out


def _misdocumented(module: types.ModuleType) -> list[str]:
    """``name.parameter`` for each documented parameter that the signature lacks."""
    bad = []
    names = getattr(module, "__all__", None)
    if names is None:
        names = [n for n, obj in vars(module).items() if not n.startswith("_")
                 and getattr(obj, "__module__", None) == module.__name__]
    targets = []
    for name in names:
        obj = getattr(module, name)
        if _is_function(obj) or inspect.isclass(obj):
            targets.append((name, obj))
        if inspect.isclass(obj):
            targets += [(f"{name}.{a}", m) for a, m in vars(obj).items()
                        if not a.startswith("_") and _is_function(
                            m.__func__ if isinstance(m, (classmethod, staticmethod)) else m)]
    for label, obj in targets:
        doc = _doc(obj)
        if not doc:
            continue
        func = getattr(obj, "py_func", obj)
        if isinstance(func, (classmethod, staticmethod)):
            func = func.__func__
        try:
            params = set(inspect.signature(func).parameters)
        except (TypeError, ValueError):
            continue
        bad += [f"{label}.{p}" for p in _documented_parameters(doc) if p not in params]
    return bad


@pytest.mark.parametrize("name", _public_modules())
def test_documented_parameters_exist(name):
    bad = _misdocumented(importlib.import_module(name))
    assert not bad, f"{name}: documented parameters not in the signature: {', '.join(bad)}"


def test_the_parameter_check_finds_a_stale_name(monkeypatch):
    src = '''
"""A module."""

def f(a, b=1, *rest, c=2, **kw):
    """F.

    Parameters
    ----------
    a, b : int
        Two.
    c
        Keyword.
    rest, kw
        The rest.
    gone : float
        Renamed long ago.

    Returns
    -------
    x : int
        Not a parameter.
    """
'''
    module = types.ModuleType("fake2")
    monkeypatch.setitem(sys.modules, "fake2", module)
    exec(compile(src, "fake2.py", "exec"), module.__dict__)
    assert _misdocumented(module) == ["f.gone"]


@pytest.mark.parametrize("name", _public_modules())
def test_public_names_have_docstrings(name):
    missing = _undocumented(importlib.import_module(name))
    assert not missing, f"{name}: no docstring for {', '.join(missing)}"


def test_the_check_finds_what_is_missing(monkeypatch):
    src = '''
"""A module."""
import dataclasses
from math import sqrt

def documented():
    """Yes."""

def bare():
    pass

def _private():
    pass

@dataclasses.dataclass
class Point:
    x: float

    @property
    def norm(self):
        return abs(self.x)

    def scaled(self, k):
        """Scaled by k."""
        return Point(k * self.x)

    def _helper(self):
        pass

class Empty:
    def go(self):
        pass
'''
    module = types.ModuleType("fake")
    monkeypatch.setitem(sys.modules, "fake", module)  # dataclasses look their module up
    exec(compile(src, "fake.py", "exec"), module.__dict__)
    assert _undocumented(module) == ["bare", "Point", "Point.norm", "Empty", "Empty.go"]
    module.__all__ = ["documented", "sqrt"]  # __all__ decides; sqrt is documented
    assert _undocumented(module) == []
    module.__doc__ = None
    assert _undocumented(module) == ["<module>"]
