"""scripts/squeeze_sides.py: a held part's lean, offset across the jaws
and turn in the gripper frame, split by the side it stood on before the
squeeze."""

import math
import unittest

from sigmatask_cell.protocol import quat_multiply as times
from .helpers import quaternion, script

squeeze_sides = script("squeeze_sides")


# A grasp from above, turned a quarter about the vertical: the gripper's x
# (the jaws' closing axis) is the base's y, its z points down.
GRASP_Q = times(quaternion([0, 0, 1], math.pi / 2), quaternion([1, 0, 0], math.pi))
GRASP = {"xyz_m": [0.5, 0.0, 0.02], "quat_wxyz": GRASP_Q}
# The part in the hand: upright (its z up, the gripper's −z), 10 mm above
# the pads' centre.
HELD_Q = quaternion([1, 0, 0], math.pi)


def trace(stood_at_base_y, lean, across, turn):
    """A locate with the part's truth `stood_at_base_y` off the grasp's
    centre along the base's y (the gripper's x), then a grasp whose truth
    is off the belief's mean by `lean` about the gripper's y, `across`
    along its x and `turn` about its z (left-multiplied, gripper frame)."""
    truth_q = times(
        times(quaternion([0, 0, 1], turn), quaternion([0, 1, 0], lean)),
        HELD_Q,
    )
    return {
        "steps": [
            {
                "index": 0,
                "verb": "locate",
                "details": {"kind": "locate"},
                "parts": {
                    "p": {
                        "frame": "base",
                        "mean": {"xyz_m": [0.5, 0.0, 0.03], "quat_wxyz": [1, 0, 0, 0]},
                        "truth": {"xyz_m": [0.5, stood_at_base_y, 0.03], "quat_wxyz": [1, 0, 0, 0]},
                    }
                },
            },
            {
                "index": 1,
                "verb": "grasp",
                "label": "pick",
                "details": {"kind": "grasp", "grasp": GRASP},
                "parts": {
                    "p": {
                        "frame": "gripper",
                        "mean": {"xyz_m": [0.0, 0.0, -0.01], "quat_wxyz": HELD_Q},
                        "truth": {"xyz_m": [across, 0.0, -0.01], "quat_wxyz": truth_q},
                    }
                },
            },
        ]
    }


class SqueezeSidesTest(unittest.TestCase):
    def test_a_held_error_reads_on_the_grippers_axes_by_the_side_it_stood_on(self):
        for stood, side in ((0.002, "+x"), (-0.002, "−x")):
            rows = list(squeeze_sides.held_rows(trace(stood, -2e-3, 27e-6, 0.1e-3), "t"))
            self.assertEqual(len(rows), 1)
            (task, step, part, got_side), (lean, across, turn) = rows[0]
            self.assertEqual((task, step, part, got_side), ("t", "1 pick", "p", side))
            self.assertAlmostEqual(lean, -2e-3, places=9)
            self.assertAlmostEqual(across, 27e-6, places=12)
            self.assertAlmostEqual(turn, 0.1e-3, places=9)

    def test_a_part_not_held_has_no_row(self):
        held = trace(0.002, 0.0, 0.0, 0.0)
        held["steps"][1]["parts"]["p"]["frame"] = "base"
        self.assertEqual(list(squeeze_sides.held_rows(held, "t")), [])

    def test_a_place_is_a_regrasp(self):
        placed = trace(0.002, 1e-3, 0.0, 0.0)
        placed["steps"][0] = dict(placed["steps"][1], index=0, verb="grasp")
        placed["steps"][1]["verb"] = "place"
        placed["steps"][1]["label"] = "down"
        sides = [key[3] for key, _ in squeeze_sides.held_rows(placed, "t")]
        self.assertEqual(sides, ["regrasp"])


if __name__ == "__main__":
    unittest.main()
