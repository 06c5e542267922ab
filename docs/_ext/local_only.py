"""Nothing of the site is fetched from elsewhere: the remote stylesheets and scripts that sphinx-gallery's
timings pages link (a CDN's jQuery and DataTables, for a sortable table) are dropped; the table stays."""

from __future__ import annotations

import re

_REMOTE = re.compile(r'^\s*<(?:link|script)\b[^>]*\b(?:href|src)="https?://[^"]*"[^>]*>(?:</script>)?\s*$', re.M)


def _drop_remote(app, docname: str, source: list[str]) -> None:
    if docname.endswith("sg_execution_times"):
        source[0] = _REMOTE.sub("", source[0])


def setup(app):
    app.connect("source-read", _drop_remote)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
