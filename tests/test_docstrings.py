"""Every public function and class has a docstring that help() shows.

Public: the names of ``fokker_planck.__all__`` and of the ``__all__`` of every module of the
package.  A docstring is "non-trivial" when the object has its own (not one inherited from
object, a builtin or a dataclass's generated signature) of at least four words; for a
function, :func:`inspect.getdoc` must not fall back on a source comment (``help()`` shows the
comment above a function that has no docstring).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import fokker_planck

MIN_WORDS = 4


def _modules():
    yield fokker_planck
    for info in pkgutil.walk_packages(fokker_planck.__path__, prefix="fokker_planck."):
        yield importlib.import_module(info.name)


def _public():
    seen = set()
    for mod in _modules():
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)) or id(obj) in seen:
                continue
            seen.add(id(obj))
            yield f"{mod.__name__}.{name}", obj


PUBLIC = sorted(_public(), key=lambda p: p[0])


def _own_doc(obj) -> str:
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else obj.__doc__
    doc = doc or ""
    if inspect.isclass(obj) and doc.startswith(obj.__name__ + "("):  # a dataclass's generated signature
        return ""
    return inspect.cleandoc(doc)


@pytest.mark.parametrize("name,obj", PUBLIC, ids=[p[0] for p in PUBLIC])
def test_public_names_have_docstrings(name, obj):
    doc = _own_doc(obj)
    assert len(doc.split()) >= MIN_WORDS, f"{name} has no docstring of its own (help() shows {inspect.getdoc(obj)!r:.60})"


def test_help_of_steady_state_is_its_docstring():
    """help(steady_state) shows the docstring, not the comment above the function."""
    doc = inspect.getdoc(fokker_planck.steady_state)
    assert doc and doc == inspect.cleandoc(fokker_planck.steady_state.__doc__)
    assert inspect.getcomments(fokker_planck.steady_state) is None or doc != inspect.getcomments(fokker_planck.steady_state).strip()


def test_evolve_documents_its_t0_entry():
    """evolve's result starts with the initial state at t = 0: its docstring says so."""
    doc = (fokker_planck.evolve.__doc__ or "") + (fokker_planck.EvolutionResult.__doc__ or "")
    assert "t = 0" in doc or "t=0" in doc


def test_every_public_name_is_counted():
    assert len(PUBLIC) > 50
