"""Every public function and method of these modules has type hints (parameters and return).

Modules being rewritten elsewhere (the engine internals, command line, figures and report) are
not listed yet.
"""

import importlib
import inspect

import pytest

MODULES = ["analysis", "config", "control", "dynamics", "equations", "errata", "errors",
           "formation", "graph", "jsonio", "metrics", "observers", "paper", "reference", "result",
           "scenario", "sensing", "simulation", "sweep", "targets"]


def _functions(mod):
    for name in mod.__all__:
        obj = getattr(mod, name)
        if inspect.isfunction(obj) or hasattr(obj, "py_func"):
            yield name, getattr(obj, "py_func", obj)
        elif inspect.isclass(obj) and obj.__module__ == mod.__name__:
            for k, v in vars(obj).items():
                if k.startswith("_") and k != "__init__":
                    continue
                f = v.__func__ if isinstance(v, (classmethod, staticmethod)) else v
                f = f.fget if isinstance(f, property) else f
                if inspect.isfunction(f):
                    yield f"{name}.{k}", f


@pytest.mark.parametrize("name", MODULES)
def test_public_functions_are_annotated(name):
    mod = importlib.import_module(f"encircle.{name}")
    missing = []
    for qual, f in _functions(mod):
        sig = inspect.signature(f)
        for p in sig.parameters.values():
            if p.name in ("self", "cls") or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            if p.annotation is inspect.Parameter.empty:
                missing.append(f"{qual}({p.name})")
        if f.__name__ != "__init__" and sig.return_annotation is inspect.Signature.empty:
            missing.append(f"{qual} -> ?")
    assert not missing, missing
