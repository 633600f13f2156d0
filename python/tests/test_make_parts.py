"""The example STL parts in the repository are what scripts/make_parts.py
writes, so that the script stays the one source of their geometry."""

import subprocess
import sys
import unittest
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "make_parts.py"


class MakePartsTest(unittest.TestCase):
    def test_the_committed_parts_are_up_to_date(self):
        result = subprocess.run(
            [sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True
        )
        self.assertEqual(result.returncode, 0, result.stdout + result.stderr)

    def test_every_part_is_a_closed_oriented_solid(self):
        sys.path.insert(0, str(SCRIPT.parent))
        try:
            import make_parts
        finally:
            sys.path.pop(0)
        for name, tris in make_parts.solids().items():
            with self.subTest(part=name):
                directed = {}
                for t in tris:
                    for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
                        directed[(a, b)] = directed.get((a, b), 0) + 1
                # Every edge once each way: closed, and oriented alike.
                for (a, b), count in directed.items():
                    self.assertEqual(count, 1, (name, a, b))
                    self.assertEqual(directed.get((b, a)), 1, (name, a, b))


if __name__ == "__main__":
    unittest.main()
