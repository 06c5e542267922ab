"""The on-disk kernel cache is keyed by the kernel sources: an edit anywhere in them always recompiles.

numba keys a cached function by its own file only, so a kernel that inlines a law piece from another file
kept its old machine code after that piece changed. The test edits a piece in a copy of the package and
runs the compiled right-hand side of the continuous solver (``kernels/continuous.py``, which inlines
``kernels/scalar.py``, which inlines ``kernels/law.py``) in fresh processes sharing one cache directory.
"""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

import unimarch  # noqa: E402
from unimarch.sim.kernels import cache  # noqa: E402

PACKAGE = Path(unimarch.__file__).resolve().parent
KERNELS = PACKAGE / "sim" / "kernels"

# one evaluation of the compiled field: robot R1 marching (eq. 7 then A^{-1}), printed with the cache stats
_PROBE = """
import json, numpy as np
from unimarch.config.presets import load_preset
from unimarch.sim.batch import compiled_rhs
from unimarch.sim.kernels import cache, continuous
sc = load_preset("paper-4.1")
rhs = compiled_rhs(sc.controller, sc.path)
y = np.array([[-0.6, 0.0, 0.1, 0.2], [-0.3, 0.0, 0.1, 0.1], [0.0, 0.0, 0.1, 0.0]]).ravel()
dy = rhs(1.0, y, np.zeros(3, dtype=np.int8))
stats = continuous.closed_loop_rhs.stats
print(json.dumps({"u": float(dy[2]), "dir": str(cache.CACHE_DIR), "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values())}))
"""


def _probe(src: Path, cache_dir: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(cache_dir)}
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, env=env, cwd=src, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_editing_an_inlined_law_piece_recompiles_every_kernel_that_inlines_it(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(PACKAGE, src / "unimarch", ignore=shutil.ignore_patterns("__pycache__"))
    law = src / "unimarch" / "sim" / "kernels" / "law.py"
    original = law.read_text()
    piece = "    return c * a[0] + s * a[1], (w if xi != 0.0 else np.nan)"
    assert piece in original, "the probe edits A^{-1} of eq. (4); update the test if that piece moved"
    shared = tmp_path / "numba-cache"

    before = _probe(src, shared)
    law.write_text(original.replace(piece, piece.replace("s * a[1],", "s * a[1] + 1000.0,")))
    edited = _probe(src, shared)
    law.write_text(original)
    again = _probe(src, shared)

    assert edited["u"] == pytest.approx(before["u"] + 1000.0, abs=1e-9)
    assert edited["dir"] != before["dir"], "an edit of a kernel source must select another cache directory"
    assert again["u"] == before["u"] and again["dir"] == before["dir"]
    # the reverted sources find their machine code again: the cache still caches
    assert before["misses"] == 1 and again["hits"] == 1 and again["misses"] == 0


def test_the_cache_key_covers_every_kernel_source_and_nothing_else(tmp_path):
    for path in KERNELS.glob("*.py"):
        shutil.copy(path, tmp_path / path.name)
    key = cache.source_hash(tmp_path)
    assert key == cache.source_hash(KERNELS)
    (tmp_path / "notes.txt").write_text("not a source")
    assert cache.source_hash(tmp_path) == key
    for name in ("law.py", "integrate.py", "layout.py", "__init__.py"):
        path = tmp_path / name
        text = path.read_text()
        path.write_text(text + "\n# an edit\n")
        assert cache.source_hash(tmp_path) != key, name
        path.write_text(text)
    (tmp_path / "extra.py").write_text("x = 1\n")
    assert cache.source_hash(tmp_path) != key


def test_the_cache_lives_under_numba_cache_dir_or_the_user_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    assert cache.cache_root() == (tmp_path / "numba", "unimarch-kernels-")
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_root() == (tmp_path / "xdg" / "unimarch", "kernels-")
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_root() == (tmp_path / "home" / ".cache" / "unimarch", "kernels-")
    assert cache.CACHE_DIR.name.endswith(cache.SOURCE_HASH[:20])


def test_an_unwritable_cache_place_disables_caching_instead_of_falling_back_to_a_stale_one(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a file where a directory should be")
    assert not cache.prepare(blocker / "kernels-x")
    assert cache.prepare(tmp_path / "kernels-y")


def test_kernel_modules_take_outside_values_through_layout_only():
    """What the kernels compile in from outside the package is part of the cache key only via layout.py."""
    allowed = {
        "__future__",
        "math",
        "typing",
        "numpy",
        "numba",
        "hashlib",
        "os",
        "shutil",
        "tempfile",
        "threading",
        "time",
        "pathlib",
        "copy",  # inlining.py: numba's inliner, no value of a kernel
        "types",
    }
    for path in KERNELS.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0:
                assert node.module.split(".")[0] in allowed, (path.name, node.module)
            elif isinstance(node, ast.ImportFrom) and node.level > 1:
                assert path.name == "layout.py", (path.name, node.module)
            elif isinstance(node, ast.Import):
                assert all(a.name.split(".")[0] in allowed for a in node.names), (path.name, node.names)


def test_importing_the_kernel_modules_compiles_nothing():
    code = (
        "import numba, unimarch.sim.batch as b\n"
        "from unimarch.sim.kernels import scalar, simd, lanes, continuous, trig, law, integrate, metrics\n"
        "mods = (scalar, simd, lanes, continuous, trig, law, integrate, metrics)\n"
        "d = [v for m in mods for v in vars(m).values() if isinstance(v, numba.core.registry.CPUDispatcher)]\n"
        "print(len(d), sum(len(x.overloads) for x in d))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    dispatchers, compiled = map(int, out.stdout.split())
    assert dispatchers > 20 and compiled == 0


def test_prange_loops_pass_their_index_to_callees_as_int64():
    """numba types a ``prange`` loop's body with an int64 index and lowers it with an unsigned one, so a
    compiled callee given the index as it comes compiles twice (uint64 and int64: ``_block_rk4`` did, a third
    of ``rk4_blocks``' compile time). Every call in a prange loop of the kernels takes ``np.int64(index)``."""
    loops = 0
    for path in KERNELS.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.For) and isinstance(node.iter, ast.Call)):
                continue
            if getattr(node.iter.func, "id", None) != "prange":
                continue
            loops += 1
            index = node.target.id
            for call in (n for n in ast.walk(node) if isinstance(n, ast.Call)):
                if ast.unparse(call.func) == "np.int64":
                    continue
                for arg in call.args:
                    assert not (isinstance(arg, ast.Name) and arg.id == index), (
                        f"{path.name}:{call.lineno}: pass np.int64({index})"
                    )
    assert loops >= 1  # rk4_blocks (a batch of scalar runs runs on threads: unimarch.sim.run_threads)
