"""The gallery's image scraper: pyplot's figures (sphinx-gallery's own scraper) and also the
``matplotlib.figure.Figure`` objects an example holds that pyplot does not manage: unimarch draws its
figures on the Agg canvas without pyplot (``unimarch.viz.style.subplots``), which the stock scraper
cannot see."""

from __future__ import annotations

import weakref
from pathlib import PurePosixPath

_saved: weakref.WeakSet = weakref.WeakSet()


def scraper(block, block_vars, gallery_conf, **kwargs) -> str:
    from matplotlib.figure import Figure
    from sphinx_gallery.scrapers import figure_rst, matplotlib_scraper

    rst = matplotlib_scraper(block, block_vars, gallery_conf, **kwargs)
    paths = []
    for value in list(block_vars["example_globals"].values()):
        if isinstance(value, Figure) and value not in _saved and value.canvas.manager is None:
            path = PurePosixPath(next(block_vars["image_path_iterator"]))
            value.savefig(path, dpi=100)
            _saved.add(value)
            paths.append(path)
    if paths:
        rst += figure_rst(paths, gallery_conf["src_dir"])
    return rst
