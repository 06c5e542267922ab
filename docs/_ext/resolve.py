"""Cross-references to the project's own objects as the docstrings write them.

The docstrings name objects the way the code reads: ``:class:`InputError``` in a module that imports it,
``:mod:`.layout``` for a sibling module, ``:attr:`ErrorDynamics.order``` for a field that the class's
Attributes section describes. Python's domain looks only in the current module and class, so this resolves
(unambiguously, or not at all, leaving the warning that ``-W`` turns into an error):

* a short name that exactly one documented ``unimarch`` object ends with;
* of several objects ending with a relative name (``.layout``), the one nearest the referring module;
* a name re-exported by a package (``unimarch.sim.kernels.compile_notice``) or another module, to the object
  where it is defined;
* a field or enum member of a documented class, to that class's entry (where its Attributes list it).

autosummary is told that a project name which is a module is the module (``unimarch.cli.main``, not the
function ``main`` that ``unimarch.cli`` re-exports).

It also escapes ``|x|`` (absolute values in the plain-text docstrings) so docutils does not read a
substitution.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import re

from docutils import nodes
from sphinx.addnodes import pending_xref
from sphinx.domains.python import PythonDomain
from sphinx.ext import autosummary
from sphinx.util.nodes import make_refnode

_ROLE_TYPES = {
    "class": ("class", "exception", "data", "attribute"),
    "exc": ("exception", "class"),
    "func": ("function", "method", "staticmethod", "classmethod"),
    "meth": ("method", "staticmethod", "classmethod", "function", "property"),
    "attr": ("attribute", "property", "data"),
    "data": ("data", "attribute"),
    "mod": ("module",),
    "obj": None,
    "const": ("data", "attribute"),
}


def _shared(a: str, b: str) -> int:
    n = 0
    for x, y in zip(a.split("."), b.split("."), strict=False):
        if x != y:
            break
        n += 1
    return n


def _nearest(matches: list, modname: str | None) -> list:
    """Of several objects, the ones that share the longest module prefix with the referring module."""
    if len(matches) < 2 or not modname:
        return matches
    best = max(_shared(name, modname) for name, _ in matches)
    near = [m for m in matches if _shared(m[0], modname) == best]
    shortest = min(m[0].count(".") for m in near)  # a tie: the sibling before a nephew
    return [m for m in near if m[0].count(".") == shortest]


_find_obj = PythonDomain.find_obj


def _find_obj_nearest(self, env, modname, classname, name, type, searchmode=0):
    matches = _find_obj(self, env, modname, classname, name, type, searchmode)
    near = _nearest(matches, modname)
    return near if len(near) == 1 else matches


def _objects(env, types):
    domain = env.get_domain("py")
    return {name: obj for name, obj in domain.objects.items()
            if name.startswith("unimarch.") and not obj.aliased and (types is None or obj.objtype in types)}


def _class_member(env, owner: str, attr: str, module: str = ""):
    """The documented class ``owner`` (a full or short name; in ``module`` first) if ``attr`` is one of its
    fields."""
    classes = _objects(env, ("class", "exception"))
    hits = [n for n in classes if n == owner or n.endswith("." + owner)]
    if len(hits) > 1 and f"{module}.{owner}" in classes:
        hits = [f"{module}.{owner}"]
    if len(hits) != 1:
        return None
    module, _, cls_name = hits[0].rpartition(".")
    try:
        cls = getattr(importlib.import_module(module), cls_name)
    except (ImportError, AttributeError):
        return None
    fields = set(getattr(cls, "__dataclass_fields__", {})) | set(getattr(cls, "_fields", ()))
    fields |= set(getattr(cls, "__annotations__", {})) | set(getattr(cls, "__members__", {}))
    listed = re.search(rf"^\s*{re.escape(attr)}\s*:", inspect.getdoc(cls) or "", re.M)  # its Attributes
    try:  # an instance attribute its methods set
        assigned = re.search(rf"\bself\.{re.escape(attr)}\b", inspect.getsource(cls))
    except (OSError, TypeError):
        assigned = None
    return (hits[0], classes[hits[0]]) if attr in fields or hasattr(cls, attr) or listed or assigned else None


def _defined_at(target: str) -> str | None:
    """``unimarch.study.sweep.SweepPlan`` -> ``unimarch.study.sweep_plan.SweepPlan``: the defining module."""
    module, _, name = target.rpartition(".")
    try:
        obj = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError):
        return None
    where, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    return f"{where}.{qualname}" if where and qualname else None


def _missing(app, env, node: pending_xref, contnode: nodes.Element):
    if node.get("refdomain") != "py" or node.get("reftype") not in _ROLE_TYPES:
        return None
    role = node["reftype"]
    target = node["reftarget"].lstrip(".~")
    if not target:
        return None
    module = node.get("py:module") or ""
    if role in ("attr", "data", "const", "obj") and "." not in target and node.get("py:class"):
        found = _class_member(env, node["py:class"], target, module)   # a bare name in a class: its field
        if found:
            return make_refnode(app.builder, node["refdoc"], found[1].docname, found[1].node_id, contnode, found[0])
    objects = _objects(env, _ROLE_TYPES[role])
    hits = _nearest([(n, o) for n, o in objects.items() if n == target or n.endswith("." + target)], module)
    if not hits and target.startswith("unimarch.") and "." in target:
        package, _, last = target.rpartition(".")
        hits = [(n, o) for n, o in objects.items() if n.startswith(package + ".") and n.endswith("." + last)]
    if not hits and target.startswith("unimarch."):  # re-exported by another module: where it is defined
        found = _defined_at(target)
        hits = [(found, objects[found])] if found in objects else []
    if not hits and role in ("attr", "data", "const", "obj"):
        owner, _, attr = target.rpartition(".")
        owner = owner or node.get("py:class") or ""
        found = _class_member(env, owner, attr, module) if owner else None
        hits = [found] if found else []
    if len(hits) != 1:
        return None
    name, obj = hits[0]
    return make_refnode(app.builder, node["refdoc"], obj.docname, obj.node_id, contnode, name)


_BARS = re.compile(r"(?<![`\\|\w])\|([A-Za-z_][\w']*)\|(?![`\w|])")


def _escape_bars(app, what, name, obj, options, lines):
    for i, line in enumerate(lines):
        if "|" in line:
            lines[i] = _BARS.sub(r"\\|\1\\|", line)


_import_by_name = autosummary._import_by_name


def _module_first(name: str, grouped_exception: bool = True):
    """autosummary imports ``unimarch.cli.main`` as the function that ``unimarch.cli`` re-exports under the
    module's name; a project name that is a module is the module."""
    if name.startswith("unimarch."):
        try:
            if importlib.util.find_spec(name) is not None:
                return importlib.import_module(name), None, name
        except (ImportError, ValueError):
            pass
    return _import_by_name(name, grouped_exception)


def setup(app):
    autosummary._import_by_name = _module_first
    PythonDomain.find_obj = _find_obj_nearest
    app.connect("missing-reference", _missing, priority=400)
    app.connect("autodoc-process-docstring", _escape_bars, priority=100)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
