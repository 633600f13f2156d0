import json
import threading
import time
import unittest

from sigmatask_cell import protocol
from sigmatask_cell.mock import MockBackend
from sigmatask_cell.server import Server, ServeOptions

from .helpers import Client

PART = {"name": "obj1", "size_m": [0.02, 0.05, 0.11], "fixed": False,
        "features": [{"name": "h1", "shape": "hole", "position_m": [0.0, 0.0, 0.055], "radius_m": 0.0045, "length_m": 0.03}]}


def down(travel=0.5, speed=0.01, newtons=5.0):
    return {"motion": {"direction": [0.0, 0.0, -1.0], "travel_m": travel, "speed_m_s": speed,
                       "stop": {"kind": "any", "of": [{"kind": "force_above", "newtons": newtons}]}}}


class ServerTest(unittest.TestCase):
    def serve(self, backend=None, **options):
        self.logs = []
        self.backend = backend or MockBackend(seed=3)
        self.server = Server(self.backend, "127.0.0.1:0", ServeOptions(**options), log=self.logs.append)
        self.server.start()
        self.addCleanup(self.server.close)
        return self.server.address

    def test_a_wrong_token_is_refused_and_the_server_serves_on(self):
        address = self.serve(token="s3cret")
        bad = Client(address, token="guess")
        self.assertEqual(bad.welcome["error"], {"kind": "protocol", "message": "wrong token"})
        self.assertIsNone(bad.read(), "the server closes after a refusal")
        bad.close()
        good = Client(address, token="s3cret")
        self.assertEqual(good.welcome["ok"]["protocol"], 1)
        good.close()

    def test_the_first_message_must_be_hello(self):
        client = Client(self.serve(), hello=False)
        reply = client.request("tool_pose")
        self.assertIn("must be `hello`", reply["error"]["message"])
        client.close()

    def test_bad_lines_get_clear_errors_and_the_session_goes_on(self):
        client = Client(self.serve())
        client.start_heartbeat()
        client.send_raw(b"{not json\n")
        self.assertIn("not a JSON object", client.read()["error"]["message"])
        reply = client.request("fly")
        self.assertEqual(reply["id"], 2)
        self.assertTrue(reply["error"]["message"].startswith("unknown op `fly`"))
        client.send_raw(b"x" * (protocol.MAX_REQUEST_BYTES + 10) + b"\n")
        self.assertIn("longer than", client.read()["error"]["message"])
        self.assertIn("not prepared", client.request("tool_pose")["error"]["message"])
        self.assertIsNone(client.request("prepare", {"parts": [PART]})["ok"])
        self.assertEqual(set(client.request("tool_pose")["ok"]), {"xyz_m", "quat_wxyz"})
        client.close()

    def test_limits_are_enforced_by_the_server_with_their_numbers(self):
        client = Client(self.serve())
        client.start_heartbeat()
        client.request("prepare", {"parts": [PART]})
        reply = client.request("move_to", {"base_from_tool": protocol.pose_to([0.5, 0, 0.3], [0, 1, 0, 0]), "speed_m_s": 2.0})
        self.assertEqual(reply["error"], {"kind": "speed_limit", "commanded": 2.0, "limit": 0.25})
        reply = client.request("guarded_move", down(newtons=400.0))
        self.assertEqual(reply["error"], {"kind": "force_limit", "measured": 400.0, "limit": 40.0})
        client.close()

    def test_a_second_client_is_refused_while_one_is_active(self):
        address = self.serve()
        first = Client(address)
        first.start_heartbeat()
        second = Client(address, hello=False)
        reply = second.read()
        self.assertTrue(reply["error"]["message"].startswith("busy:"))
        second.close()
        first.close()

    def test_a_guarded_move_stops_on_the_part(self):
        client = Client(self.serve())
        client.start_heartbeat()
        client.request("prepare", {"parts": [PART]})
        over = protocol.pose_to([0.555, 0.01, 0.3], [0, 1, 0, 0])
        self.assertIsNone(client.request("move_to", {"base_from_tool": over, "speed_m_s": 0.2})["ok"])
        reply = client.request("guarded_move", down())
        self.assertEqual(reply["ok"]["kind"], "contact", reply)
        z = reply["ok"]["base_from_tool"]["xyz_m"][2]
        self.assertLess(z, 0.111)
        self.assertGreater(z, 0.109)
        client.close()

    def test_a_lapsed_heartbeat_stops_the_motion_within_250_ms(self):
        backend = MockBackend(seed=1, realtime=True)
        client = Client(self.serve(backend))
        client.start_heartbeat()
        client.request("prepare", {"parts": [PART]})
        path = {"waypoints_m": [[0.5, 0.3, 0.0], [0.9, 0.0, 0.0]], "speed_m_s": 0.001, "press_force_n": 10.0, "press_axis": [0, 0, -1]}
        client.send({"id": 99, "op": "follow_compliant", "args": {"path": path, "stop": {"kind": "timeout", "seconds": 60}}})
        time.sleep(0.2)
        self.assertEqual(backend.pressing, 10.0)
        client.stop_heartbeat()
        silent_from = time.monotonic()
        while backend.pressing and time.monotonic() - silent_from < 2:
            time.sleep(0.001)
        stopped_after = time.monotonic() - silent_from
        self.assertEqual(backend.pressing, 0.0)
        self.assertLess(stopped_after, 0.25 + 0.05, "the last heartbeat went out up to 50 ms before")
        self.assertIsNone(client.read(), "a lapsed session is closed by the server")
        deadline = time.monotonic() + 2
        while not any("lapsed" in line for line in self.logs) and time.monotonic() < deadline:
            time.sleep(0.01)
        self.assertTrue(any("heartbeat lapsed" in line for line in self.logs), self.logs)
        client.close()

    def test_a_closed_connection_stops_the_motion_at_once(self):
        backend = MockBackend(seed=1, realtime=True)
        client = Client(self.serve(backend))
        client.start_heartbeat()
        client.request("prepare", {"parts": [PART]})
        path = {"waypoints_m": [[0.5, 0.3, 0.0]], "speed_m_s": 0.001, "press_force_n": 10.0, "press_axis": [0, 0, -1]}
        client.send({"id": 7, "op": "follow_compliant", "args": {"path": path, "stop": {"kind": "timeout", "seconds": 60}}})
        time.sleep(0.1)
        self.assertEqual(backend.pressing, 10.0)
        closed = time.monotonic()
        client.close()
        while backend.pressing and time.monotonic() - closed < 2:
            time.sleep(0.001)
        self.assertLess(time.monotonic() - closed, 0.1)

    def test_random_lines_never_kill_the_server(self):
        import random
        rng = random.Random(5)
        address = self.serve()
        client = Client(address)
        client.start_heartbeat()
        valid = [json.dumps({"id": 1, "op": "prepare", "args": {"parts": [PART]}}),
                 json.dumps({"id": 2, "op": "guarded_move", "args": down()}),
                 json.dumps({"id": 3, "op": "open_gripper", "args": {"width_m": 0.05}})]
        for i in range(300):
            line = bytearray(rng.choice(valid).encode())
            for _ in range(rng.randint(1, 4)):
                at = rng.randrange(len(line))
                line[at] = rng.choice(b'{}[]":,0123456789.-eEnul abcxyz')
            client.send_raw(bytes(line).replace(b"\n", b" ") + b"\n")
            self.assertIsNotNone(client.read(), "the server answers every line")
        self.assertEqual(set(client.request("prepare", {"parts": [PART]})), {"id", "ok", "now_s"})
        client.close()


if __name__ == "__main__":
    unittest.main()
