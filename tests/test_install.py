"""What `pip install unimarch` brings: every default command works without extras; a missing part is one line.

The slow test builds the wheel and installs it, with no extras and nothing from this environment, into a
new virtual environment, then runs the default commands there as a new user would.
"""

from __future__ import annotations

import ast
import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from unimarch.cli.main import main
from unimarch.extras import OPTIONAL, describe_missing, pip_install
from unimarch.viz.files import RUN_FIGURES

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
ALIASES = ("plots", "fast", "sweep")  # former extras, now in the core dependencies


def _dist(requirement: str) -> str:
    return re.split(r"[=<>!~;\[ ]", requirement, maxsplit=1)[0].lower().replace("_", "-")


CORE = {_dist(r) for r in PYPROJECT["dependencies"]}
EXTRAS = {name: {_dist(r) for r in reqs} for name, reqs in PYPROJECT["optional-dependencies"].items()}


# ------------------------------------------------------------------------------------ what belongs where
REQUIREMENTS = PYPROJECT["dependencies"] + [r for rs in PYPROJECT["optional-dependencies"].values() for r in rs]


def _constraints() -> dict[str, str]:
    """constraints.txt: distribution name (normalised) -> the exact tested version."""
    out = {}
    for line in (ROOT / "constraints.txt").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version, f"constraints.txt: {line!r} is not an exact pin NAME==VERSION"
            out[_dist(name)] = version
    return out


def test_dependencies_are_ranges_whose_lower_bound_is_the_tested_version():
    """Ranges, not pins (installable beside other packages); the tested set is constraints.txt, exact."""
    from packaging.requirements import Requirement
    from packaging.version import Version

    tested = _constraints()
    assert "unimarch" not in tested
    for text in REQUIREMENTS:
        req = Requirement(text)
        name = _dist(req.name)
        assert name in tested, f"{name} is declared in pyproject.toml but not pinned in constraints.txt"
        assert Version(tested[name]) in req.specifier, f"constraints.txt's {name}=={tested[name]} is outside {text}"
        lower = [s for s in req.specifier if s.operator in (">=", "==")]
        assert lower, f"{text}: no lower bound"
        if name != "ruff":  # the linter is exact on purpose (its rules change with minor versions)
            assert not [s for s in req.specifier if s.operator == "=="], f"{text}: a range, not a pin"
            # the lower bound is a version the suite passed with: the tested one (constraints.txt)
            assert Version(lower[0].version) == Version(tested[name]), (text, tested[name])


def test_the_environment_is_the_tested_set():
    """What this suite runs with is what constraints.txt says (`make` installs from it)."""
    tested = _constraints()
    for text in REQUIREMENTS:
        name = _dist(text)
        try:
            installed = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue  # an extra this environment does not have
        assert installed == tested[name], f"{name} {installed} installed, constraints.txt says {tested[name]}"


def test_optional_modules_name_existing_extras_that_install_them():
    provided = importlib.metadata.packages_distributions()  # mcap_ros2 comes from mcap-ros2-support
    for module, extra in OPTIONAL.items():
        dists = {d.lower() for d in provided.get(module, [])} or {module.replace("_", "-")}
        assert dists & EXTRAS[extra], (module, extra)
        assert not dists & CORE
    assert all(EXTRAS[a] == set() for a in ALIASES)  # `pip install 'unimarch[plots]'` still resolves


def _third_party_imports() -> dict[str, set[str]]:
    """Top-level modules imported anywhere in the package, outside the standard library -> the files."""
    found: dict[str, set[str]] = {}
    for file in (ROOT / "src" / "unimarch").rglob("*.py"):
        for node in ast.walk(ast.parse(file.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top != "unimarch":
                    found.setdefault(top, set()).add(file.name)
    return found


def test_every_imported_package_is_a_core_dependency_or_optional():
    """An import added without its dependency (or an optional one used without an extra) fails here."""
    provided = importlib.metadata.packages_distributions()
    imports = _third_party_imports()
    assert {"numpy", "matplotlib", "numba", "pyarrow", "distributed"} <= set(imports)  # the scan sees them
    for top, files in imports.items():
        dists = {d.lower().replace("_", "-") for d in provided.get(top, [])}
        if top in OPTIONAL:
            assert dists & EXTRAS[OPTIONAL[top]], (top, files)
        else:
            assert dists & CORE, f"{top} (imported in {sorted(files)}) is not a core dependency"


def _test_imports() -> dict[str, set[str]]:
    """Top-level third-party modules the tests import (statements and ``pytest.importorskip("x")``) -> files."""
    tests = ROOT / "tests"
    local = {f.stem for f in tests.rglob("*.py")} | {"tests"}
    found: dict[str, set[str]] = {}
    for file in tests.rglob("*.py"):
        for node in ast.walk(ast.parse(file.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            elif (
                isinstance(node, ast.Call)
                and getattr(node.func, "attr", "") == "importorskip"
                and node.args
                and isinstance(node.args[0], ast.Constant)
            ):
                names = [str(node.args[0].value)]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top not in local and top != "unimarch":
                    found.setdefault(top, set()).add(file.name)
    return found


def test_every_package_the_tests_import_is_declared():
    """A test that imports a package only some other dependency happens to bring (psutil once, packaging)
    breaks on a clean install of ``.[test]``: each one is a core dependency or in an extra."""
    provided = importlib.metadata.packages_distributions()
    imports = _test_imports()
    assert {"pytest", "hypothesis", "psutil", "packaging", "numpy"} <= set(imports)  # the scan sees them
    declared = CORE.union(*EXTRAS.values())
    for top, files in imports.items():
        dists = {d.lower().replace("_", "-") for d in provided.get(top, [])} or {top.replace("_", "-")}
        assert dists & declared, f"{top} (imported in {sorted(files)}) is not declared in pyproject.toml"


# ------------------------------------------------------------------------------ a missing part, one line
def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    lines = [line for line in err if line.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in "\n".join(err) and "internal error" not in lines[0], err
    return lines[0]


def test_sweep_on_a_cluster_without_the_cluster_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` now fails as if absent
    out = tmp_path / "d2"
    rc = main(
        ["sweep", "paper-4.1", "--vary", "controller.k0=1:2:2", "--scheduler", "tcp://127.0.0.1:1", "--out", str(out)]
    )
    line = _one_error_line(capsys)
    assert rc == 2 and "--scheduler" in line and pip_install("cluster") in line
    assert not out.exists()


@pytest.mark.parametrize(
    ("module", "code", "words"),
    [
        ("distributed", 2, pip_install("cluster")),
        ("dask.dataframe", 2, pip_install("cluster")),
        ("matplotlib", 1, "installation is broken"),
        ("no_such_module", 1, "installation is broken"),
    ],
)
def test_a_module_missing_inside_a_command(module, code, words, monkeypatch, capsys):
    """Whatever import fails deep inside a command: one line and exit 2 (an extra) or 1 (a broken install)."""
    import unimarch.config.presets as presets

    def missing():
        raise ModuleNotFoundError(f"No module named {module!r}", name=module)

    monkeypatch.setattr(presets, "list_presets", missing)
    assert main(["presets"]) == code
    line = _one_error_line(capsys)
    assert words in line and module.split(".")[0] in line
    if code == 1:
        assert "pip install --force-reinstall unimarch" in line


def test_a_real_failed_import_of_a_core_module(tmp_path, monkeypatch, capsys):
    """Not a raised stand-in: the import statement itself fails (the module halted in sys.modules)."""
    monkeypatch.setitem(sys.modules, "scipy.integrate", None)
    rc = main(["run", "--out", str(tmp_path / "r"), "--no-plots", "--set", "simulation.t_final=0.2"])
    line = _one_error_line(capsys)
    assert rc == 1 and "'scipy.integrate'" in line and "installation is broken" in line


def test_the_message_when_the_name_is_only_in_the_text():
    message, optional = describe_missing(ModuleNotFoundError("No module named 'distributed.client'"))
    assert optional and pip_install("cluster") in message


# ------------------------------------------------------------------------- a wheel in a new environment
def _venv_env(tmp: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env.update(PYTHONWARNINGS="ignore", MPLCONFIGDIR=str(tmp / "mpl"), NUMBA_CACHE_DIR=str(tmp / "numba"))
    return env


def _sh(*cmd, cwd: Path, env=None, timeout=600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )


def _build_distributions(tmp_path: Path) -> tuple[Path, Path]:
    """``python -m build`` (an sdist, then the wheel built from it) of a copy of the checkout; ``twine check``."""
    # build from a copy: setuptools writes build/ and *.egg-info into the tree it builds
    src = tmp_path / "checkout"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE", "CHANGELOG.md", "CITATION.cff"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "src", src / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    dist = tmp_path / "dist"
    # an isolated build environment with the build-system's setuptools (>= 77: the SPDX license field),
    # as `pip wheel` and every user's `pip install` make it
    proc = _sh(sys.executable, "-m", "build", "--outdir", dist, src, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    (sdist,) = dist.glob("unimarch-*.tar.gz")
    (wheel,) = dist.glob("unimarch-*.whl")
    proc = _sh(sys.executable, "-m", "twine", "check", "--strict", sdist, wheel, cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.count("PASSED") == 2, proc.stdout + proc.stderr
    return sdist, wheel


@pytest.fixture(scope="module")
def distributions(tmp_path_factory):
    return _build_distributions(tmp_path_factory.mktemp("build"))


@pytest.mark.slow
def test_the_sdist_and_wheel_pass_twine_and_hold_the_package(distributions):
    import tarfile
    import zipfile

    sdist, wheel = distributions
    version = PYPROJECT["version"]
    assert sdist.name == f"unimarch-{version}.tar.gz" and wheel.name.startswith(f"unimarch-{version}-")
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        meta = zf.read(f"unimarch-{version}.dist-info/METADATA").decode()
    assert "unimarch/__init__.py" in names and "unimarch/scenarios/paper-4.1.toml" in names
    assert any(n.endswith("licenses/LICENSE") for n in names), "the wheel carries the license file"
    assert "License-Expression: MIT" in meta and "Requires-Dist: numpy<3,>=2.4.6" in meta
    with tarfile.open(sdist) as tf:
        members = {m.name.split("/", 1)[1] for m in tf.getmembers() if "/" in m.name}
    assert {"LICENSE", "README.md", "pyproject.toml", "src/unimarch/cli/main.py"} <= members


@pytest.mark.slow
def test_the_wheel_without_extras_runs_every_default_command(distributions, tmp_path):
    _, wheel = distributions

    # a new environment: nothing of this one is visible (no --system-site-packages); this pip installs
    # into it (--python), without byte-compiling every installed module first (--no-compile)
    venv = tmp_path / "venv"
    try:
        _check_a_new_environment(venv, wheel, tmp_path)
    finally:
        shutil.rmtree(venv, ignore_errors=True)  # ~0.8 GB; pytest keeps the temporary folders of past runs


def _check_a_new_environment(venv: Path, wheel: Path, tmp_path: Path) -> None:
    proc = _sh(sys.executable, "-m", "venv", "--without-pip", venv, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    py, exe = venv / "bin" / "python", venv / "bin" / "unimarch"
    proc = _sh(sys.executable, "-m", "pip", "--python", py, "install", "--no-compile", "-q", wheel, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    proc = _sh(sys.executable, "-m", "pip", "--python", py, "check", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr

    env = _venv_env(tmp_path)
    probe = (
        "import importlib.util, unimarch; print(unimarch.__file__); "
        "print([m for m in ('dask', 'distributed') if importlib.util.find_spec(m)])"
    )
    proc = _sh(py, "-c", probe, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr
    where, extras = proc.stdout.splitlines()
    assert Path(where).is_relative_to(venv) and extras == "[]"

    def unimarch(*args):
        proc = _sh(exe, *args, cwd=tmp_path, env=env)
        assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr, proc.stderr
        return proc

    proc = unimarch("run", "--out", "R")  # the default command: the paper's run, figures and report
    assert proc.returncode == 0, proc.stderr
    run = tmp_path / "R"
    for stem in RUN_FIGURES:  # PNG by default; SVG only on request
        assert (run / f"{stem}.png").stat().st_size > 0, stem
        assert not (run / f"{stem}.svg").exists(), stem
    assert "<img" in (run / "report.html").read_text(encoding="utf-8")

    proc = unimarch("plot", "R", "--formats", "png,svg")
    assert proc.returncode == 0, proc.stderr
    for stem in RUN_FIGURES:
        assert (run / f"{stem}.svg").stat().st_size > 0, stem

    proc = unimarch("animate", "R", "--duration", "1", "--fps", "4")  # MP4 through imageio-ffmpeg
    assert proc.returncode == 0, proc.stderr
    assert (run / "animation.gif").stat().st_size > 0 and (run / "animation.mp4").stat().st_size > 0

    proc = unimarch("analyze", "--json")
    assert proc.returncode == 0, proc.stderr

    proc = unimarch(
        "sweep",
        "paper-4.1",
        "--vary",
        "controller.k0=1:2:2",
        "--engine",
        "numpy",
        "--set",
        "simulation.t_final=0.5",
        "--out",
        "S",
        "--quiet",
        "--no-figures",
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "S" / "runs.parquet").stat().st_size > 0

    # the Dask cluster is the one part a user opts into: without it, one line naming the extra
    proc = unimarch(
        "sweep", "paper-4.1", "--vary", "controller.k0=1:2:2", "--scheduler", "tcp://127.0.0.1:1", "--out", "D2"
    )
    assert proc.returncode == 2, proc.stderr
    assert pip_install("cluster") in proc.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "D2").exists()
