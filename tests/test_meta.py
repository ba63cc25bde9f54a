"""Meta-tests: every module declares __all__, every exported name exists and has a
docstring, and the documented keyword arguments of simulate are its real ones."""

import importlib
import inspect
import pkgutil

import pytest

import encircle

MODULES = sorted(m.name for m in pkgutil.walk_packages(encircle.__path__, "encircle.")
                 if not m.name.endswith("__main__"))


@pytest.mark.parametrize("name", MODULES)
def test_module_declares_all_and_documents_it(name):
    mod = importlib.import_module(name)
    assert mod.__doc__, f"{name} has no module docstring"
    assert hasattr(mod, "__all__"), f"{name} declares no __all__"
    for item in mod.__all__:
        assert hasattr(mod, item), f"{name}.__all__ names {item!r}, which does not exist"
        obj = getattr(mod, item)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert obj.__doc__, f"{name}.{item} has no docstring"


@pytest.mark.parametrize("fn", [encircle.simulate, encircle.simulate_many])
def test_simulate_docstring_names_every_keyword(fn):
    params = [p for p in inspect.signature(fn).parameters if p not in ("scenario", "scenarios", "parallel")]
    doc = (encircle.simulate.__doc__ or "")
    for p in params:
        assert p in doc, f"{fn.__name__}: keyword {p!r} is not documented"
