"""Every public function and method documents its parameters and what it returns (numpydoc).

As python-control's ``test_docstrings``: for each name in a module's ``__all__`` (and each
public method of the classes there), the docstring must have a ``Parameters`` section
naming every argument (``x, y : ...`` counts for both) and, unless it returns None, a
``Returns`` (or ``Yields``) section. Every entry of those sections (``name : type`` or a
return type) carries a description: at least one indented line under it saying what the
value means (unit, shape). Properties need a docstring only; dataclass fields are
documented by the attribute docstrings beneath them.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from collections.abc import Callable, Iterator
from typing import Any

import pytest

import delta_ctrl

SECTION = re.compile(r"^\s*([A-Z][a-z]+)\s*\n\s*-{3,}\s*$", re.M)


def _modules() -> list[str]:
    names = ["delta_ctrl"]
    for info in pkgutil.walk_packages(delta_ctrl.__path__, "delta_ctrl."):
        if not info.name.rsplit(".", 1)[-1].startswith("_"):
            names.append(info.name)
    return sorted(names)


def _sections(doc: str) -> dict[str, str]:
    """The numpydoc sections of a docstring: title -> body."""
    text = inspect.cleandoc(doc)
    marks = list(SECTION.finditer(text))
    return {m.group(1): text[m.end(): marks[k + 1].start() if k + 1 < len(marks) else len(text)]
            for k, m in enumerate(marks)}


def _documented_names(body: str) -> set[str]:
    """The names of a Parameters section: the unindented ``a, b : type`` lines."""
    names: set[str] = set()
    for line in body.splitlines():
        if line.strip() and not line.startswith((" ", "\t")):
            head = line.split(" : ", 1)[0].rstrip(":").strip()
            names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


def _undescribed(body: str) -> list[str]:
    """The unindented entries of a section body that have no indented description line under them."""
    lines = body.splitlines()
    out = []
    for i, line in enumerate(lines):
        if line.strip() and not line.startswith((" ", "\t")):
            nxt = next((m for m in lines[i + 1:] if m.strip()), "")
            if not nxt.startswith((" ", "\t")):
                out.append(line.strip())
    return out


def _public_callables() -> Iterator[tuple[str, Callable[..., Any]]]:
    seen: set[int] = set()
    for modname in _modules():
        mod = importlib.import_module(modname)
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name, None)
            if obj is None or id(obj) in seen or getattr(obj, "__module__", None) != modname:
                continue  # re-exported: checked where it is defined
            seen.add(id(obj))
            if inspect.isfunction(obj):
                yield f"{modname}.{name}", obj
            elif inspect.isclass(obj):
                for mname, member in vars(obj).items():
                    if mname.startswith("_") or isinstance(member, property):
                        continue
                    fn = member.__func__ if isinstance(member, (classmethod, staticmethod)) else member
                    if inspect.isfunction(fn):
                        yield f"{modname}.{name}.{mname}", fn


def problems(qualname: str, fn: Callable[..., Any]) -> list[str]:
    """What the docstring of ``fn`` lacks (empty when complete)."""
    doc = inspect.getdoc(fn)
    if not doc:
        return [f"{qualname}: no docstring"]
    sig = inspect.signature(fn)
    params = [p.name for p in sig.parameters.values() if p.name not in ("self", "cls")]
    sections = _sections(doc)
    out = []
    if params:
        if "Parameters" not in sections:
            out.append(f"{qualname}: no Parameters section (arguments {', '.join(params)})")
        else:
            missing = [p for p in params if p not in _documented_names(sections["Parameters"])]
            if missing:
                out.append(f"{qualname}: Parameters does not name {', '.join(missing)}")
    for title in ("Parameters", "Returns", "Yields"):
        out += [f"{qualname}: {title} entry {e!r} has no description" for e in _undescribed(sections.get(title, ""))]
    ret = sig.return_annotation
    returns_none = ret in (None, "None", inspect.Signature.empty) and ret is not inspect.Signature.empty
    if ret is inspect.Signature.empty:
        out.append(f"{qualname}: no return annotation")
    elif not returns_none and not {"Returns", "Yields"} & set(sections):
        out.append(f"{qualname}: no Returns section")
    return out


def test_every_public_function_has_parameters_and_returns() -> None:
    found = [p for qualname, fn in _public_callables() for p in problems(qualname, fn)]
    assert not found, f"{len(found)} docstring problems:\n" + "\n".join(found)


def test_the_meta_test_sees_what_is_missing() -> None:
    def complete(a: int, b: int = 0) -> int:
        """Add.

        Parameters
        ----------
        a, b : int
            Numbers.

        Returns
        -------
        int
            Their sum.
        """
        return a + b

    def lacking(a: int, *, scale: float = 1.0) -> float:
        """Scale.

        Parameters
        ----------
        a : int
        """
        return a * scale

    def nothing(x: int) -> None:
        """Nothing to return.

        Parameters
        ----------
        x : int
            Ignored.
        """

    def terse(a: int) -> int:
        """Names and types only.

        Parameters
        ----------
        a : int

        Returns
        -------
        int
        """
        return a

    assert problems("complete", complete) == []
    assert problems("nothing", nothing) == []
    assert problems("lacking", lacking) == ["lacking: Parameters does not name scale",
                                            "lacking: Parameters entry 'a : int' has no description",
                                            "lacking: no Returns section"]
    assert problems("terse", terse) == ["terse: Parameters entry 'a : int' has no description",
                                        "terse: Returns entry 'int' has no description"]


@pytest.mark.parametrize("modname", _modules())
def test_every_module_declares_its_public_names(modname: str) -> None:
    mod = importlib.import_module(modname)
    assert hasattr(mod, "__all__") or modname.endswith("__main__"), modname
    assert mod.__doc__, f"{modname} has no module docstring"


def test_the_facade_covers_the_design_story_and_every_error() -> None:
    from delta_ctrl import errors

    for name in delta_ctrl.__all__:
        assert getattr(delta_ctrl, name) is not None, name
    story = {"DeltaModel", "Gains", "Workspace", "compute_bounds", "certify_trajectory", "make_trajectory",
             "ControllerSpec", "Simulator", "compare", "write_report"}
    assert story <= set(delta_ctrl.__all__)
    # every exception class of the package lives in errors.py, and the façade exports each
    classes = {n for n, o in vars(errors).items() if isinstance(o, type) and issubclass(o, Exception)
               and o.__module__ == errors.__name__}
    assert classes == set(errors.__all__) and classes <= set(delta_ctrl.__all__)
    for modname in _modules():
        for n, o in vars(importlib.import_module(modname)).items():
            if isinstance(o, type) and issubclass(o, Exception) and o.__module__ == modname:
                assert modname == "delta_ctrl.errors", f"{modname}.{n}: error classes belong in errors.py"
