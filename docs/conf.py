"""Sphinx configuration of the unimarch documentation (``make docs`` builds it into docs/_build/html).

Nothing is downloaded while building: no intersphinx inventories, no remote images or scripts (the
pages contain no math, so no MathJax is loaded either); the gallery's examples run on this machine.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))  # _ext: the API index page, the cross-reference resolver
# this checkout's sources, whatever the environment has installed (the gallery runs in this process too)
sys.path.insert(0, str(ROOT / "src"))
os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), *filter(None, [os.environ.get("PYTHONPATH")])])

import unimarch  # noqa: E402

project = "unimarch"
author = "the unimarch developers"
copyright = "2026, the unimarch developers"
release = unimarch.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
    "sphinx_click",
    "sphinx_copybutton",
    "sphinx_gallery.gen_gallery",
    "_ext.api_index",
    "_ext.resolve",
    "_ext.local_only",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "sweeps", "Thumbs.db", ".DS_Store", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip", "auto_examples/*.json"]
templates_path = ["_templates"]

# --------------------------------------------------------------------------- warnings are errors (-W)
# Every cross-reference to the project's own objects must resolve. References into other libraries
# (numpy, scipy, matplotlib, click, the standard library ...) would need their inventories, which are
# not fetched: those, and builtin types, are not checked.
nitpicky = True
# The module pages list their submodules by full name (``unimarch.cli.main``, not ``main``, which is also
# the function that ``unimarch.cli`` re-exports); autosummary would prefer the short form.
suppress_warnings = ["autosummary.import_cycle"]
_EXTERNAL = (r"(?:np|numpy|scipy|matplotlib|mpl|plt|click|pathlib|typing|collections|concurrent|"
             r"multiprocessing|subprocess|threading|socket|datetime|enum|dataclasses|io|os|re|json|"
             r"pyarrow|pa|pandas|dask|distributed|numba|sympy|sp|cyclonedds|rosbags|mcap|networkx|nx|"
             r"PIL|rich|tomllib|tomli_w|types|abc|contextlib|functools|logging|signal|argparse|"
             r"collections\.abc|_io|_thread|ctypes|array|queue|weakref|importlib|struct|ast|tempfile|"
             r"shutil|sys|time|math|inspect|operator|itertools|hashlib|zipfile|tarfile|uuid|warnings)\b.*")
_BUILTINS = (r"(?:int|float|str|bytes|bool|complex|list|tuple|dict|set|frozenset|object|type|None|"
             r"callable|Callable|Iterable|Iterator|Sequence|Mapping|Any|Literal|Optional|Union|"
             r"NamedTuple|Path|ndarray|array_like|array-like|optional|default|Self|ClassVar|Generator|"
             r"Exception|ValueError|TypeError|KeyError|RuntimeError|OSError|TimeoutError|"
             r"ModuleNotFoundError|ImportError|SystemExit|KeyboardInterrupt|BaseException|"
             r"NotImplementedError|FileNotFoundError|FileExistsError|PermissionError|AttributeError|"
             r"IndexError|ArithmeticError|FloatingPointError|ZeroDivisionError|OverflowError|"
             r"StopIteration|LookupError|AssertionError|EOFError|MemoryError|Warning|UserWarning|"
             r"RuntimeWarning|DeprecationWarning)")
nitpick_ignore_regex = [
    (r"py:.*", _EXTERNAL),
    (r"py:.*", _BUILTINS),
    (r"py:.*", r"(?:.*\.)?_\w+"),  # private names (never documented)
    (r"py:class", r"tuple\[.*"),  # Sphinx splits ``tuple[Vary, ...]`` of a dataclass field at the comma
]

# ----------------------------------------------------------------------------- API reference
autosummary_generate = True
autosummary_imported_members = False


def _module_constants() -> dict[str, list[str]]:
    """Module -> the public names it assigns at its top level (its constants), documented or not."""
    import ast

    out = {}
    src = ROOT / "src"
    for file in sorted((src / "unimarch").rglob("*.py")):
        parts = file.relative_to(src).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        names = []
        for node in ast.parse(file.read_text(encoding="utf-8")).body:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(
                node, ast.AnnAssign) else []
            for target in targets:
                elts = target.elts if isinstance(target, ast.Tuple) else [target]
                names += [e.id for e in elts if isinstance(e, ast.Name) and not e.id.startswith("_")
                          and e.id != "__all__"]
        out[module] = list(dict.fromkeys(names))
    return out


autosummary_context = {"module_constants": _module_constants()}
autosummary_ignore_module_all = True
autodoc_default_options = {"show-inheritance": True, "member-order": "bysource"}
autodoc_typehints = "signature"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
add_module_names = False
python_use_unqualified_type_names = True
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_attributes_as_param_list = True

# ------------------------------------------------------------------------------ Markdown (MyST)
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 4

# ---------------------------------------------------------------------------------- the gallery
os.environ.setdefault("MPLBACKEND", "Agg")
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples" / "gallery"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "ignore_pattern": r"__init__\.py",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": False,
    "only_warn_on_example_error": False,
    "show_memory": False,
    "reset_modules": ("matplotlib",),
    "capture_repr": (),
    "matplotlib_animations": False,
    "image_scrapers": ("_ext.figure_scraper.scraper",),   # pyplot figures and unimarch's Agg-canvas ones
    "backreferences_dir": "api/backreferences",
    "doc_module": ("unimarch",),
    "inspect_global_variables": False,
    "prefer_full_module": {r"unimarch\..*"},
    "write_computation_times": True,
    "show_signature": False,
    "default_thumb_file": None,
    "plot_gallery": "True",
}

# ------------------------------------------------------------------------------------------ HTML
html_theme = "pydata_sphinx_theme"
html_title = f"unimarch {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 6,
    "use_edit_page_button": False,
    "icon_links": [],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
    "secondary_sidebar_items": ["page-toc"],
}
html_context = {"default_mode": "light"}
copybutton_prompt_text = r"\$ |>>> |\.\.\. "
copybutton_prompt_is_regexp = True
