"""Every module of the package imports (its optional dependencies present): a module no test reaches still has
to load, and a broken import fails here by the module's name."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from unimarch.extras import OPTIONAL  # the optional packages, each with its extra

SRC = Path(__file__).resolve().parents[1] / "src" / "unimarch"
MODULES = sorted(
    ".".join(("unimarch", *f.relative_to(SRC).with_suffix("").parts)).removesuffix(".__init__")
    for f in SRC.rglob("*.py")
    if f.name != "__main__.py"
)


@pytest.mark.parametrize("module", MODULES)
def test_module_imports(module):
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in OPTIONAL:  # only an extra that is not installed
            pytest.skip(f"{module} needs {exc.name} (unimarch[{OPTIONAL[exc.name.split('.')[0]]}])")
        raise


def test_the_package_runs_as_a_module():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "unimarch", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "Usage" in out.stdout
