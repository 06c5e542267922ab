"""Writes api/unimarch.rst, the page of the top-level names, from ``unimarch.__all__`` at every build.

Each name is listed where it is defined (``unimarch.simulate`` is :func:`unimarch.sim.simulate.simulate`),
so every object is described once, on its module's page, and a new export appears without editing a page.
"""

from __future__ import annotations

from pathlib import Path

_GROUPS = {
    "model": "The model: the unicycle, paths, formations, laws and switching (eqs. 1-17)",
    "sim": "Simulation and metrics",
    "theory": "Theorem 1 as a tool",
    "config": "Scenarios",
    "study": "Results on disk",
    "errors": "Errors",
}


def _page() -> str:
    import unimarch

    rows: dict[str, list[str]] = {key: [] for key in _GROUPS}
    for name in unimarch.__all__:
        if name == "__version__":
            continue
        obj = getattr(unimarch, name)
        module = obj.__module__
        rows[module.split(".")[1]].append(f"{module}.{name}")
    head = "The top level: ``unimarch``"
    out = [head, "=" * len(head), "", ".. module:: unimarch", "", ".. currentmodule:: None", "",
           "Every name of ``unimarch.__all__`` is importable from the package itself (``from unimarch import",
           "simulate``); the tables link to the page of the module that defines it.", ""]
    for key, title in _GROUPS.items():
        out += [title, "-" * len(title), "", ".. autosummary::", ""]
        out += [f"   {item}" for item in rows[key]] + [""]
    out += ["Version", "-------", "", ".. py:data:: unimarch.__version__", "",
            f"   The installed version, ``{unimarch.__version__}``.", ""]
    return "\n".join(out)


def _write(app) -> None:
    target = Path(app.srcdir) / "api" / "unimarch.rst"
    text = _page()
    if not target.exists() or target.read_text(encoding="utf-8") != text:
        target.write_text(text, encoding="utf-8")


def setup(app):
    app.connect("builder-inited", _write)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
