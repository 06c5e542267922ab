"""A graph's trajectory figure draws its links at one instant, the other instants as the robots alone
(issue 19, item 7: graph-5 drew every link at every instant, a web of dotted lines)."""

import pytest

pytest.importorskip("matplotlib")

from unimarch.config.presets import load_preset  # noqa: E402
from unimarch.viz.figures import fig_trajectories  # noqa: E402
from unimarch.viz.style import pyplot  # noqa: E402


def _link_gids(fig):
    return [ln.get_gid() for ln in fig.axes[0].lines if (ln.get_gid() or "").startswith("link-")]


def test_graph_links_are_drawn_at_one_instant():
    res = load_preset("graph-5").with_override("simulation.t_final", 0.5).run()
    assert not res.formation.is_tree
    fig = fig_trajectories(res, instants=5)
    try:
        gids = _link_gids(fig)
        assert sorted(gids) == sorted(f"link-R{c + 1}-R{p + 1}" for c, p in res.formation.links())
    finally:
        pyplot().close(fig)


def test_a_chain_keeps_its_links_at_every_instant_as_in_the_paper():
    res = load_preset("paper-4.1").with_override("simulation.t_final", 2.0).run()
    fig = fig_trajectories(res, instants=4)
    try:
        assert len(_link_gids(fig)) == 4 * len(res.formation.links())
    finally:
        pyplot().close(fig)
