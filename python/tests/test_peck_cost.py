"""scripts/peck_cost.py: the model's time for the pecks a trace took."""

import unittest
from .helpers import script

peck_cost = script("peck_cost")


def insert(points, found, search_time):
    return {
        "details": {
            "kind": "insert",
            "pecks": {"points_m": points},
            "found_at_offset_m": found,
            "search_time_s": search_time,
        }
    }


class PeckCostTest(unittest.TestCase):
    def test_each_peck_before_the_one_that_went_in_is_counted_with_its_own_step(self):
        # Two steps, of 1 mm and 3 mm: each lifts 0.5 mm and steps as
        # minimum-jerk moves at 5 mm/s, presses 0.5 mm and rests five
        # times; the last presses 2 mm further. The fourth peck is not made.
        points = [[0.0, 0.0], [1e-3, 0.0], [1e-3, 3e-3], [0.0, 3e-3]]
        trace = {"steps": [insert(points, points[2], 2.5)]}
        first = (1.875 * 1.5e-3 + 0.5e-3) / 5e-3 + 0.5
        second = (1.875 * 3.5e-3 + 0.5e-3) / 5e-3 + 0.5
        [(taken, took, model)] = peck_cost.pecked(trace, 0.1)
        self.assertEqual((taken, took), (2, 2.5))
        self.assertAlmostEqual(model, first + second + 0.4, places=12)

    def test_a_catch_at_the_first_contact_and_other_steps_stand_apart(self):
        points = [[0.0, 0.0], [1e-3, 0.0]]
        trace = {
            "steps": [
                {"details": {"kind": "locate"}},
                insert(points, None, 0.0),
                {"details": {"kind": "insert", "pecks": None, "search_time_s": 1.0}},
            ]
        }
        self.assertEqual(peck_cost.pecked(trace, 0.1), [None])


if __name__ == "__main__":
    unittest.main()
