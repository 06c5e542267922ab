"""The README's Quick start runs top to bottom on a machine where `make demo` ran (issue 19, item 7)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def _quick_start() -> list[str]:
    text = README.read_text(encoding="utf-8")
    block = text[text.index("## Quick start") :]
    block = block[: block.index("\n## ", 4)]
    return [ln.strip() for ln in block.splitlines() if ln.strip().startswith(".venv/bin/unimarch")]


def test_every_file_a_quick_start_line_reads_is_written_by_an_earlier_line():
    written: set[str] = set()
    for line in _quick_start():
        command = line.split("#")[0]
        reads = [w for w in command.split()[2:] if w.endswith(".toml")]
        for file in reads:
            assert ">" + " " + file in command or file in written, f"{file} is read before it is written: {line}"
        written |= set(re.findall(r">\s*(\S+\.toml)", command))


def test_the_reproduce_line_runs_after_make_demo_wrote_its_directory():
    makefile = (README.parent / "Makefile").read_text(encoding="utf-8")
    demo_out = re.search(r"unimarch reproduce --out (\S+)", makefile).group(1)
    for line in _quick_start():
        if " reproduce " in line and f"--out {demo_out}" in line:
            assert "--force" in line.split("#")[0], line
