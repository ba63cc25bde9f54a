"""Every public function and method of these modules has type hints (parameters and return).

Not listed yet: the engine internals, schema, simulation (``evaluate_rhs``), laws.base
(``pair_term``), the command line, figures and report.
"""

import importlib
import inspect

import pytest

MODULES = ["paper.analysis", "io.canonical", "io.checking", "io.frames", "io.initial", "io.overrides",
           "io.scenario_file", "io.sections", "io.target_table", "io.tomlio", "model.dynamics",
           "paper.equations", "paper.errata",
           "errors", "model.formation", "model.graph", "io.jsonio", "model.laws",
           "model.laws.bounded", "model.laws.fractional", "model.registry", "measure.metrics",
           "model.observers", "paper.scenarios", "paper.reference", "run.result",
           "model.scenario", "model.sensing", "studies.sweep.file", "studies.sweep.plan",
           "studies.sweep.store", "studies.sweep.executor", "model.targets"]


def _functions(mod):
    for name in mod.__all__:
        obj = getattr(mod, name)
        if inspect.isfunction(obj) or hasattr(obj, "py_func"):
            f = getattr(obj, "py_func", obj)
            if f.__module__ == mod.__name__:  # a re-export is checked where it is defined
                yield name, f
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
