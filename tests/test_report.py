"""The run report's segmentation (hop_height/report.py)."""

from hop_height.report import HopRow, segments


def _row(t_bottom_s: float, t_landing_s: float) -> HopRow:
    return HopRow(t_landing_s, t_bottom_s, 0.5, 0.5, 0.5, 0.5, 1200.0, 0.3, 30.0)


def test_a_hop_in_whose_flight_the_ground_moves_opens_the_ground_segment():
    rows = [_row(0.9, 1.8), _row(2.9, 3.8), _row(3.9, 4.3), _row(4.8, 5.2), _row(9.1, 9.9)]
    segs = segments(rows, [(0.0, "ground 0.48 m"), (0.0, "target 0.50 m"), (4.0, "ground 0.00 m"),
                           (9.0, "target 0.30 m")])
    by_label = {s.label: [r.t_bottom_s for r in s.rows] for s in segs}
    assert by_label == {"ground 0.48 m": [], "target 0.50 m": [0.9, 2.9], "ground 0.00 m": [3.9, 4.8],
                        "target 0.30 m": [9.1]}


def test_a_target_change_takes_the_hops_whose_bottom_came_after_it():
    rows = [_row(8.9, 9.4), _row(9.2, 9.9)]   # the first landed after the change but chose k before it
    segs = segments(rows, [(0.0, "target 0.50 m"), (9.0, "target 0.30 m")])
    assert [len(s.rows) for s in segs] == [1, 1] and segs[1].rows[0].t_bottom_s == 9.2
