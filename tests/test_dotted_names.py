"""Every dotted ``unimarch.…`` name in the package's docstrings and messages names something that exists (a
renamed module once left fifteen stale names, one in a user-facing error)."""

from __future__ import annotations

import ast
import importlib
import io
import re
import tokenize
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "unimarch"
NAME = re.compile(r"\bunimarch(?:\.[A-Za-z_][A-Za-z0-9_]*)+")


def _strings():
    """``(where, name)`` of every name in a string (docstrings, messages), a comment or a shipped scenario."""
    for file in sorted(SRC.rglob("*.py")):
        text = file.read_text()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                for match in NAME.finditer(node.value):
                    yield f"{file.relative_to(SRC)}:{node.lineno}", match.group(0).rstrip(".")
        for token in tokenize.generate_tokens(io.StringIO(text).readline):
            if token.type == tokenize.COMMENT:
                for match in NAME.finditer(token.string):
                    yield f"{file.relative_to(SRC)}:{token.start[0]}", match.group(0).rstrip(".")
    for file in sorted(SRC.rglob("*.toml")):
        for k, line in enumerate(file.read_text().splitlines(), 1):
            for match in NAME.finditer(line):
                yield f"{file.relative_to(SRC)}:{k}", match.group(0).rstrip(".")


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            fields = getattr(obj, "__dataclass_fields__", {})
            if attr in fields:  # a field without a default is no class attribute
                return attr == parts[-1]
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def test_every_dotted_name_resolves():
    stale = sorted({f"{where}: {name}" for where, name in _strings() if not _resolves(name)})
    assert not stale, "names of nothing:\n" + "\n".join(stale)
