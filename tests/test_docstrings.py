"""Every public object has a docstring, and every parameter its numpydoc section names exists.

After python-control's ``docstrings_test.py``: documentation that names a parameter the
signature does not have (a renamed or removed argument) is a bug a user will hit.
"""

import inspect
import re

import pytest

import mimoilc

PUBLIC = [getattr(mimoilc, n) for n in mimoilc.__all__]
CALLABLES = [o for o in PUBLIC if inspect.isfunction(o) or inspect.isclass(o)]


def _documented_parameters(doc: str) -> list[str]:
    m = re.search(r"\n\s*Parameters\n\s*-+\n(.*?)(\n\s*\n\s*[A-Z][a-z]+\n\s*-+\n|\Z)", doc, re.S)
    if not m:
        return []
    names = []
    for line in m.group(1).splitlines():
        # inspect.getdoc dedents: parameter lines start in column 0, descriptions are indented
        hit = re.match(r"^(\*{0,2}[A-Za-z_][\w, *]*?)\s*(:|$)", line)
        if hit:
            names += [n.strip().lstrip("*") for n in hit.group(1).split(",")]
    return [n for n in names if n]


@pytest.mark.parametrize("obj", PUBLIC, ids=lambda o: getattr(o, "__name__", str(o)))
def test_public_object_has_docstring(obj):
    if inspect.isclass(obj) or inspect.isfunction(obj):
        assert inspect.getdoc(obj), f"{obj.__name__} has no docstring"


@pytest.mark.parametrize("obj", CALLABLES, ids=lambda o: o.__name__)
def test_documented_parameters_exist(obj):
    doc = inspect.getdoc(obj) or ""
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        pytest.skip("no signature")
    params = set(sig.parameters)
    missing = [n for n in _documented_parameters("\n" + doc) if n not in params]
    assert not missing, f"{obj.__name__} documents parameters it does not take: {missing}"
