"""scripts/honesty.py's per-axis figures: the error of a trace's truth
against its mean along the part's own axes, over the covariance's
diagonal in the part's frame."""

import math
import unittest

from sigmatask_cell.protocol import quat_multiply as times
from .helpers import quaternion, script

honesty = script("honesty")


def diagonal(values):
    return [[values[i] if i == j else 0.0 for j in range(3)] for i in range(3)]


class AxisZ2Test(unittest.TestCase):
    def test_an_error_along_the_parts_own_axes_reads_on_those_axes(self):
        # The mean turned a quarter about z: the part's x is the world's y.
        mean_q = quaternion([0, 0, 1], math.pi / 2)
        # The truth 2 mm along the part's x (the world's y) and turned
        # 3 mrad about the part's y (right-multiplied: in the part frame).
        truth_q = times(mean_q, quaternion([0, 1, 0], 3e-3))
        record = {
            "mean": {"xyz_m": [0.5, 0.1, 0.02], "quat_wxyz": mean_q},
            "truth": {"xyz_m": [0.5, 0.102, 0.02], "quat_wxyz": truth_q},
            "cov_trans_part_frame": diagonal([1e-6, 4e-6, 1e-8]),
            "cov_rot_part_frame": diagonal([1e-6, 9e-6, 0.0]),
        }
        z2 = honesty.axis_z2(record)
        expected = [4.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        for axis, (got, want) in enumerate(zip(z2, expected)):
            self.assertAlmostEqual(got, want, places=6, msg=f"axis {axis}: {z2}")

    def test_a_relative_error_reads_on_the_references_axes(self):
        # The mean turned a quarter about the reference's z; the truth 2 mm
        # along the reference's y and turned 3 mrad about the reference's x
        # (left-multiplied), which is the mean's −y: it must read on x.
        mean_q = quaternion([0, 0, 1], math.pi / 2)
        truth_q = times(quaternion([1, 0, 0], 3e-3), mean_q)
        record = {
            "mean": {"xyz_m": [0.01, 0.0, 0.05], "quat_wxyz": mean_q},
            "truth": {"xyz_m": [0.01, 0.002, 0.05], "quat_wxyz": truth_q},
            "sigma": {"x_m": 1e-3, "y_m": 1e-3, "z_m": 1e-5, "rx_rad": 1e-3, "ry_rad": 1e-3, "rz_rad": 0.0},
        }
        z2 = honesty.relative_axis_z2(record)
        expected = [0.0, 4.0, 0.0, 9.0, 0.0, 0.0]
        for axis, (got, want) in enumerate(zip(z2, expected)):
            self.assertAlmostEqual(got, want, places=6, msg=f"axis {axis}: {z2}")

    def test_a_record_without_its_truth_has_no_figures(self):
        self.assertIsNone(honesty.axis_z2({"mean": {"xyz_m": [0, 0, 0], "quat_wxyz": [1, 0, 0, 0]}}))

    def test_the_rotation_vector_holds_near_a_half_turn(self):
        axis = [0.6, -0.8, 0.0]
        for angle in (0.4, math.pi - 1e-7, math.pi):
            v = honesty.rotation_log(honesty.rotation(quaternion(axis, angle)))
            norm = math.sqrt(sum(e * e for e in v))
            self.assertAlmostEqual(norm, angle, places=6)
            # The axis itself; at a half turn, up to its sign (both are one).
            dot = sum(e * a for e, a in zip(v, axis)) / norm
            self.assertAlmostEqual(dot if angle < math.pi else abs(dot), 1.0, places=6)


if __name__ == "__main__":
    unittest.main()
