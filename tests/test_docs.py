"""The documentation site as a reader meets it: pages opened in headless Chromium, links followed.

``make test`` has these tests build the site first (``UNIMARCH_DOCS_BUILD='make docs'``: Sphinx with warnings as
errors, the gallery executed; the build is this file's first test, so under ``pytest -n 2 --dist loadfile`` one
worker builds while the other runs the rest of the suite); without that variable they read the docs/_build/html
that ``make docs`` left. The pages are served from a loopback HTTP server (127.0.0.1, a free
port) that adds a probe script to each HTML page: it records script errors, ``console.error`` calls,
resources that fail to load and every request the page makes, and after ``load`` the state of every image.
"""

from __future__ import annotations

import functools
import html
import json
import os
import re
import subprocess
import tempfile
import threading
from functools import partial
from html.parser import HTMLParser
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urljoin, urlsplit

import pytest

from tests.browser import CHROMIUM_FLAGS, chromium
from unimarch.cli.main import cli

SITE = Path(__file__).resolve().parents[1] / "docs" / "_build" / "html"
PAGES = [
    "index.html",
    "api/generated/unimarch.sim.simulate.html",
    "cli.html",
    "auto_examples/plot_01_three_laws.html",
    "auto_examples/plot_05_string_stability.html",
]

_PROBE = """<script>
window.__seen = {errors: [], console: []};
window.addEventListener('error', function (e) {
  var t = e.target || {};
  var what = 'failed to load ' + (t.tagName || '?') + ' ' + String(t.src || t.href || '').slice(0, 80);
  window.__seen.errors.push(e.message || what);
}, true);
window.addEventListener('unhandledrejection', function (e) { window.__seen.errors.push('rejection ' + e.reason); });
var __err = console.error;
console.error = function () {
  window.__seen.console.push(Array.prototype.join.call(arguments, ' '));
  __err.apply(console, arguments);
};
window.addEventListener('load', function () {
  setTimeout(function () {
    var s = window.__seen;
    s.images = Array.prototype.map.call(document.images, function (i) {
      return {src: i.currentSrc || i.src, complete: i.complete, w: i.naturalWidth, h: i.naturalHeight};
    });
    s.requests = performance.getEntriesByType('resource').map(function (r) { return r.name; });
    s.title = document.title;
    var out = document.createElement('pre');
    out.id = '__probe';
    out.textContent = JSON.stringify(s);
    document.body.appendChild(out);
  }, 500);
});
</script>"""

#: A page made by the server itself, with a missing image and a broken link: the checks must see both.
BROKEN = (
    '<html><head><title>broken</title></head><body><img src="no-such.png"><a href="no-such.html">x</a></body></html>'
)


class _Handler(SimpleHTTPRequestHandler):
    def log_message(self, *args):  # quiet
        pass

    def do_GET(self):  # noqa: N802 (http.server's name)
        path = urlsplit(self.path).path
        if path == "/__broken__.html":
            return self._send(BROKEN.replace("<head>", "<head>" + _PROBE, 1).encode())
        file = Path(self.translate_path(path))
        if file.suffix == ".html" and file.is_file():
            text = file.read_text(encoding="utf-8").replace("<head>", "<head>" + _PROBE, 1)
            return self._send(text.encode())
        return super().do_GET()

    def _send(self, body: bytes):
        self.send_response(200)
        self.send_header("Content-Type", "text/html; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)


#: The command that builds the site (``make test`` sets it to ``make docs``); unset: the site is already built.
DOCS_BUILD = os.environ.get("UNIMARCH_DOCS_BUILD", "")


@functools.cache
def _build() -> subprocess.CompletedProcess | None:
    if not DOCS_BUILD:
        return None
    root = Path(__file__).resolve().parents[1]
    return subprocess.run(DOCS_BUILD, shell=True, cwd=root, capture_output=True, text=True, check=False)


@pytest.fixture(autouse=True)
def _built(request):
    """Every test here reads the site: it is built first (once), and a failed build fails them all."""
    proc = _build()
    if proc is not None and proc.returncode != 0 and request.node.originalname != "test_the_site_builds":
        pytest.fail(f"the site's build ({DOCS_BUILD}) failed: see test_the_site_builds")


def test_the_site_builds():
    """The build (when this run makes it) exits 0: with ``-W --keep-going`` every warning fails it."""
    proc = _build()
    if proc is not None:
        out = (proc.stdout + proc.stderr)[-20000:]
        assert proc.returncode == 0, f"{DOCS_BUILD} exited {proc.returncode}:\n{out}"
    assert (SITE / "index.html").is_file(), f"{SITE} has no index.html: build the site first with `make docs`"


@pytest.fixture(scope="module")
def site():
    if not (SITE / "index.html").is_file():
        pytest.fail(f"{SITE} has no index.html: build the site first with `make docs` (make test does)")
    server = ThreadingHTTPServer(("127.0.0.1", 0), partial(_Handler, directory=str(SITE)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


def _open(url: str) -> dict:
    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile:
        cmd = [chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--dump-dom", url]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    m = re.search(r'<pre id="__probe">(.*?)</pre>', proc.stdout, re.S)
    assert m, f"no probe output from {url} (exit {proc.returncode}); stderr tail: {proc.stderr[-800:]}"
    return json.loads(html.unescape(m.group(1)))


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.hrefs, self.ids = [], set()

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if attrs.get("id"):
            self.ids.add(attrs["id"])
        if tag == "a" and attrs.get("name"):
            self.ids.add(attrs["name"])
        if tag in ("a", "link") and attrs.get("href"):
            self.hrefs.append(attrs["href"])


def _parse(file: Path) -> _Links:
    stat = file.stat()
    return _parse_version(file, stat.st_mtime_ns, stat.st_size)


@functools.cache
def _parse_version(file: Path, mtime_ns: int, size: int) -> _Links:
    """One parse per version of a file (a page links to its own fragments many times)."""
    parser = _Links()
    parser.feed(file.read_text(encoding="utf-8"))
    return parser


def broken_links(page: Path, root: Path) -> list[str]:
    """Links of ``page`` into the site (relative ones) whose file or ``#fragment`` does not exist."""
    bad = []
    for href in _parse(page).hrefs:
        parts = urlsplit(href)
        if parts.scheme or parts.netloc or href.startswith(("mailto:", "javascript:")):
            continue  # outside the site (not fetched by the build; a reader's own browser follows them)
        target = page if not parts.path else Path(os.path.normpath(unquote(urljoin(page.as_posix(), parts.path))))
        if target.is_dir():
            target = target / "index.html"
        if not target.is_file() or not target.resolve().is_relative_to(root.resolve()):
            bad.append(href)
        elif parts.fragment and target.suffix == ".html" and unquote(parts.fragment) not in _parse(target).ids:
            bad.append(href)
    return bad


def _assert_page_ok(seen: dict, base: str, min_images: int) -> None:
    assert seen["errors"] == [] and seen["console"] == [], (seen["errors"], seen["console"])
    assert len(seen["images"]) >= min_images, seen["images"]
    bad = [i for i in seen["images"] if not (i["complete"] and i["w"] > 0 and i["h"] > 0)]
    assert not bad, bad
    outside = [r for r in seen["requests"] if not r.startswith(base) and not r.startswith("data:")]
    assert not outside, f"the page fetched from outside the site: {outside}"


# ------------------------------------------------------------------------------------- in the browser
@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES)
def test_the_page_loads_with_every_image_and_no_error(site, page):
    seen = _open(site + page)
    _assert_page_ok(seen, site, min_images=1 if page.startswith("auto_examples/") else 0)
    assert "unimarch" in seen["title"]
    assert broken_links(SITE / page, SITE) == []


def test_the_checks_see_a_missing_image_and_a_broken_link(site, tmp_path):
    seen = _open(site + "__broken__.html")
    assert [i for i in seen["images"] if i["w"] == 0] and seen["errors"]
    page = tmp_path / "broken.html"
    page.write_text(BROKEN, encoding="utf-8")
    (tmp_path / "ok.html").write_text('<p id="here">x</p>', encoding="utf-8")
    assert broken_links(page, tmp_path) == ["no-such.html"]
    page.write_text('<a href="ok.html#here">a</a><a href="ok.html#gone">b</a>', encoding="utf-8")
    assert broken_links(page, tmp_path) == ["ok.html#gone"]


# ------------------------------------------------------------------------------------- the whole site
def test_no_internal_link_of_any_page_is_broken():
    pages = sorted(p for p in SITE.rglob("*.html") if "_static" not in p.relative_to(SITE).parts)  # not templates
    assert len(pages) > 50
    bad = {str(p.relative_to(SITE)): b for p in pages if (b := broken_links(p, SITE))}
    assert not bad, bad


def test_no_page_loads_anything_from_outside_the_site():
    """Scripts, stylesheets, images and frames of every page are the site's own files (a reader offline sees
    the same site); links to elsewhere are only followed by a reader who clicks them."""
    remote = re.compile(r'<(?:script|img|iframe|source)\b[^>]*\bsrc="(?:https?:)?//|<link\b[^>]*\bhref="(?:https?:)?//')
    loads = [str(p.relative_to(SITE)) for p in SITE.rglob("*.html") if remote.search(p.read_text(encoding="utf-8"))]
    assert not loads, loads


def test_the_cli_page_documents_every_command():
    text = (SITE / "cli.html").read_text(encoding="utf-8")

    def commands(group, prefix):
        for name, command in group.commands.items():
            yield f"{prefix} {name}"
            if hasattr(command, "commands"):
                yield from commands(command, f"{prefix} {name}")

    names = list(commands(cli, "unimarch"))
    assert len(names) >= 14
    missing = [n for n in names if f'id="{n.replace(" ", "-")}' not in text]
    assert not missing, missing


def test_the_api_reference_lists_every_exported_name_and_links_it():
    import unimarch

    page = SITE / "api" / "unimarch.html"
    links = _parse(page).hrefs
    for name in unimarch.__all__:
        if name == "__version__":
            continue
        obj = getattr(unimarch, name)
        target = f"{obj.__module__}.{name}"
        assert any(h.endswith(f"#{target}") for h in links), f"{name}: no link to {target}"


def test_every_gallery_example_ran_and_shows_its_figure_and_output():
    examples = sorted((Path(__file__).resolve().parents[1] / "examples" / "gallery").glob("plot_*.py"))
    assert len(examples) >= 12
    for example in examples:
        page = SITE / "auto_examples" / f"{example.stem}.html"
        text = page.read_text(encoding="utf-8")
        assert "sphx-glr-single-img" in text or "sphx-glr-multi-img" in text, f"{example.name}: no figure"
        assert "sphx-glr-script-out" in text, f"{example.name}: no printed output"
