"""One-line messages of the command line say what they mean (issue 19, item 7)."""

from unimarch.cli.run import proximity_warning


def test_the_touch_warning_names_each_distance_with_its_own_pair():
    near = {"contact": True, "first_contact_pair": ["R1", "R2"], "contact_distance": 0.21, "first_contact_t": 1.5,
            "time_in_contact": 0.4, "min_distance": 0.12, "min_distance_pair": ["R1", "R3"], "min_distance_t": 3.0}
    line = proximity_warning(near)
    assert line.startswith("robots touch: R1-R2 closer than 2 x radius = 0.21 m from t = 1.5 s")
    assert "closest approach 0.12 m (R1-R3 at t = 3 s)" in line
    same = proximity_warning({**near, "min_distance_pair": ["R1", "R2"]})
    assert "closest approach 0.12 m (see" in same and "R1-R3" not in same
