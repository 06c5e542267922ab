"""The public API: top-level names, the README's Python example, scenarios built in code saved as TOML."""

from __future__ import annotations

import dataclasses
import enum
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

import unimarch

README = Path(__file__).resolve().parents[1] / "README.md"


_SECTIONS = (
    "Parameters",
    "Attributes",
    "Returns",
    "Yields",
    "Raises",
    "Warns",
    "Notes",
    "Examples",
    "See Also",
    "References",
    "Other Parameters",
    "Methods",
)
#: A method that overrides a documented one may say so instead of repeating it: "See :meth:`Base.name`".
_SEE = re.compile(r"See :meth:`~?(?:[\w.]+\.)?(\w+)\.(\w+)`")


def _own_doc(obj) -> str:
    """The object's own docstring (not one inherited from a base class, as ``inspect.getdoc`` would give)."""
    return inspect.cleandoc(obj.__doc__) if isinstance(getattr(obj, "__doc__", None), str) else ""


def _sections(doc: str) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    current = None
    lines = doc.splitlines()
    for i, line in enumerate(lines):
        underline = lines[i + 1].strip() if i + 1 < len(lines) else ""
        if line.strip() in _SECTIONS and underline and set(underline) == {"-"}:
            current = out.setdefault(line.strip(), [])
        elif current is not None and not (line.strip() and set(line.strip()) == {"-"}):
            current.append(line)
    return out


def _entries(lines: list[str]) -> set[str]:
    """Names that start an unindented line of a section (``name : type``): one entry per parameter."""
    return {re.split(r"[\s:,]", line, maxsplit=1)[0].lstrip("*") for line in lines if line and not line[0].isspace()}


def _signature(func) -> tuple[list[str], bool]:
    sig = inspect.signature(func)
    returns = sig.return_annotation not in (inspect.Signature.empty, None, "None")
    return [p for p in sig.parameters if p not in ("self", "cls")], returns


def _gaps(obj, params: list[str], returns: bool, owner=None) -> list[str]:
    doc = _own_doc(obj)
    if not doc:
        return ["no docstring"]
    see = _SEE.search(doc)
    if see and owner is not None and not _sections(doc).keys() & {"Parameters", "Returns", "Yields"}:
        base = getattr(vars(inspect.getmodule(owner)).get(see.group(1)), see.group(2), None)
        if base is None:
            return [f"refers to {see.group(1)}.{see.group(2)}, which does not exist"]
        base_params, base_returns = _signature(base)
        if base_params != params:
            return [f"parameters {params} differ from {see.group(1)}.{see.group(2)}'s {base_params}"]
        return [f"(via {see.group(0)}) {gap}" for gap in _gaps(base, base_params, returns or base_returns)]
    sections = _sections(doc)
    listed = _entries(sections.get("Parameters", [])) | _entries(sections.get("Attributes", []))
    gaps = [f"no Parameters entry for {p!r}" for p in params if p not in listed]
    if returns and not sections.keys() & {"Returns", "Yields"}:
        gaps.append("no Returns section")
    return gaps


def _class_gaps(cls) -> dict[str, list[str]]:
    """The class (its fields, or its constructor's parameters) and its own public methods and properties."""
    if issubclass(cls, enum.Enum):
        return {"": [] if _own_doc(cls) else ["no docstring"]}
    if dataclasses.is_dataclass(cls):
        params = [f.name for f in dataclasses.fields(cls) if f.init]
    elif hasattr(cls, "_fields"):  # NamedTuple
        params = list(cls._fields)
    else:
        params = _signature(cls.__init__)[0] if "__init__" in vars(cls) else []
    out = {"": _gaps(cls, params, False)}
    for attr, raw in sorted(vars(cls).items()):
        if attr.startswith("_"):
            continue
        if isinstance(raw, property):
            out[attr] = [] if _own_doc(raw) else ["no docstring"]
        elif isinstance(raw, (staticmethod, classmethod)) or inspect.isfunction(raw):
            func = raw.__func__ if isinstance(raw, (staticmethod, classmethod)) else raw
            out[attr] = _gaps(func, *_signature(func), owner=cls)
    return out


_DOCUMENTED = sorted(
    name
    for name in set(unimarch.__all__) - {"__version__"}
    if not (inspect.isclass(getattr(unimarch, name)) and issubclass(getattr(unimarch, name), BaseException))
)


@pytest.mark.parametrize("name", _DOCUMENTED)
def test_every_public_name_has_a_numpydoc_docstring_listing_its_parameters_and_returns(name):
    """Functions, classes (fields or constructor parameters) and the classes' public methods and properties.

    Every parameter other than self/cls starts a line of ``Parameters`` (for a dataclass or NamedTuple,
    ``Parameters`` or ``Attributes`` lists the fields); a return annotation other than None needs ``Returns``
    or ``Yields``; a property needs a docstring. A method whose docstring says ``See :meth:`Base.name``` (a
    class of the same module) and has no sections of its own is held to that method's docstring instead.
    """
    obj = getattr(unimarch, name)
    if inspect.isclass(obj):
        gaps = {f"{name}.{attr}" if attr else name: g for attr, g in _class_gaps(obj).items()}
    else:
        gaps = {name: _gaps(obj, *_signature(obj))}
    missing = [f"{where}: {', '.join(g)}" for where, g in gaps.items() if g]
    assert not missing, "numpydoc gaps:\n  " + "\n  ".join(missing)


def test_the_docstring_check_finds_the_gaps_it_is_meant_to_find():
    def documented(a, b: int = 0) -> int:
        """Sum.

        Parameters
        ----------
        a : int
            First.
        b : int
            Second.

        Returns
        -------
        int
        """

    def combined(a, b) -> None:
        """Sum.

        Parameters
        ----------
        a, b : int
            Both; ``b`` is not at the start of a line.
        """

    def undocumented(a):
        pass

    assert _gaps(documented, *_signature(documented)) == []
    assert _gaps(combined, *_signature(combined)) == ["no Parameters entry for 'b'"]
    assert _gaps(undocumented, *_signature(undocumented)) == ["no docstring"]
    documented.__doc__ = documented.__doc__.replace("Returns", "Notes")
    assert _gaps(documented, *_signature(documented)) == ["no Returns section"]


def test_a_method_may_refer_to_the_documented_method_it_implements_but_only_with_the_same_parameters():
    def evaluate(self, t):
        """m of this path. See :meth:`ReferencePath.evaluate`."""

    def evaluate_more(self, t, extra):
        """m of this path. See :meth:`ReferencePath.evaluate`."""

    def elsewhere(self, t):
        """m of this path. See :meth:`ReferencePath.nowhere`."""

    circle = unimarch.Circle
    assert _gaps(evaluate, *_signature(evaluate), owner=circle) == []
    assert _gaps(evaluate_more, *_signature(evaluate_more), owner=circle) == [
        "parameters ['t', 'extra'] differ from ReferencePath.evaluate's ['t']"
    ]
    assert _gaps(elsewhere, *_signature(elsewhere), owner=circle) == [
        "refers to ReferencePath.nowhere, which does not exist"
    ]


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        unimarch.simulat  # noqa: B018


def test_the_readme_python_example_runs(tmp_path, monkeypatch):
    text = README.read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert "from unimarch import" in block
    namespace: dict = {}
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "README", "exec"), namespace)  # noqa: S102
    assert 0.1 < namespace["compute_metrics"](namespace["result"])["J_integral"] < 0.2
    assert unimarch.load_scenario(tmp_path / "my-scenario.toml").controller.law == "eta2"


def test_a_scenario_built_in_code_saves_as_toml_and_loads_back(tmp_path):
    sc = unimarch.load_preset("paper-4.3").with_overrides([("controller.law", "eta3"), ("simulation.t_final", 2.0)])
    file = tmp_path / "mine.toml"
    file.write_text(sc.to_toml())
    again = unimarch.load_scenario(file)
    assert again.to_dict() == sc.to_dict()
    a, b = sc.run(), again.run()
    np.testing.assert_array_equal(a.states, b.states)
    assert "[changed: controller.law = 'eta3'" in again.description
