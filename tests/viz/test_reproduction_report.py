"""Regression: the reproduction report's physics section draws its figure through the public ``drawn_figure``
(a merge left it calling the former private name, a NameError whenever ``reproduce --physics`` wrote a report)."""

from __future__ import annotations

from unimarch.viz import reproduction_report as report


def test_the_physics_section_of_the_reproduction_report_renders(tmp_path):
    section = report._sec_4_3_physics(tmp_path, {"sec_4_3_physics": {"label": "assumed YSR-A", "J_integral": 1.0}})
    assert "Fig. 8, simulation vs a physics simulation" in "".join(section)
