"""The ur_rtde mapping, against a recording fake of ur_rtde's control and
receive interfaces: which calls, in which order, with which arguments."""

import threading
import time
import unittest

from sigmatask_cell import protocol
from sigmatask_cell.backend import CancelToken
from sigmatask_cell.mock import facts
from sigmatask_cell.protocol import CellError
from sigmatask_cell.server import Server, ServeOptions
from sigmatask_cell.ur_rtde_backend import DT_S, URBackend

from .helpers import Client

SURFACE_Z = 0.1
HOLE_XY = (0.5, 0.004)
STIFFNESS = 20000.0
DOWN = [0.0, 0.0, -1.0]


class FakeRobot:
    """ur_rtde's RTDEControlInterface and RTDEReceiveInterface in one: records
    every control call (the receive side's reads are not recorded), and moves a point tool over a surface with a hole."""

    def __init__(self, realtime=False):
        self.calls = []
        self.pose = [0.5, 0.0, 0.15, 3.14159265, 0.0, 0.0]  # 5 cm above the surface
        self.velocity = [0.0] * 6
        self.force_mode = None
        self.async_polls = 0
        self.fail = {}
        self.on_cycle = None
        self.realtime = realtime
        self.poses_read = []
        self.control = Recorder(self, "control")
        self.receive = Recorder(self, "receive")

    def names(self):
        return [name for name, _ in self.calls]

    def surface(self, x, y):
        if (x - HOLE_XY[0]) ** 2 + (y - HOLE_XY[1]) ** 2 < 0.0005 ** 2:
            return SURFACE_Z - 0.02
        return SURFACE_Z

    def force(self):
        penetration = self.surface(*self.pose[:2]) - self.pose[2]
        return [0.0, 0.0, max(0.0, penetration) * STIFFNESS, 0.0, 0.0, 0.0]

    # Control answers.
    def initPeriod(self):
        return len(self.calls)

    def waitPeriod(self, t0):
        for k in range(3):
            self.pose[k] += self.velocity[k] * DT_S
        if self.force_mode is not None:
            self.pose[2] = self.surface(*self.pose[:2]) - abs(self.force_mode) / STIFFNESS
        if self.on_cycle:
            self.on_cycle()
        if self.realtime:
            time.sleep(DT_S)

    def speedL(self, xd, acceleration, t):
        self.velocity = list(xd)

    def speedStop(self, a=10.0):
        self.velocity = [0.0] * 6

    def forceMode(self, frame, selection, wrench, kind, limits):
        self.force_mode = wrench[2]

    def forceModeStop(self):
        self.force_mode = None

    def servoL(self, pose, speed, acceleration, t, lookahead, gain):
        self.pose[0], self.pose[1] = pose[0], pose[1]

    def getAsyncOperationProgress(self):
        self.async_polls += 1
        return 0 if self.async_polls < 3 else -1

    def isPoseWithinSafetyLimits(self, pose):
        return True

    # Receive answers.
    def getActualTCPPose(self):
        self.poses_read.append(list(self.pose))
        return list(self.pose)

    def getActualTCPForce(self):
        return self.force()


class Recorder:
    def __init__(self, robot, side):
        self.robot = robot
        self.side = side

    def __getattr__(self, name):
        def call(*args):
            if self.side == "control":
                self.robot.calls.append((name, args))
            if name in self.robot.fail:
                self.robot.fail[name] -= 1
                if self.robot.fail[name] <= 0:
                    raise RuntimeError("ur_rtde: %s failed" % name)
            answer = getattr(FakeRobot, name, None)
            return answer(self.robot, *args) if answer else None
        return call


def backend(robot):
    return URBackend(robot.control, robot.receive, facts(), sleep=lambda s: None)


def guarded(travel=0.2, newtons=5.0):
    return {"direction": DOWN, "travel_m": travel, "speed_m_s": 0.01,
            "stop": {"kind": "any", "of": [{"kind": "force_above", "newtons": newtons}]}}


def path(to_y=0.01, speed=0.002):
    return {"waypoints_m": [[0.5, to_y, 0.0]], "speed_m_s": speed, "press_force_n": 10.0, "press_axis": DOWN}


DROP = {"kind": "any", "of": [{"kind": "depth_drop", "metres": 0.001}, {"kind": "timeout", "seconds": 30.0}]}


class URMappingTest(unittest.TestCase):
    def test_prepare_sets_the_tcp_zeroes_the_sensor_and_arms_the_watchdog(self):
        robot = FakeRobot()
        ur = URBackend(robot.control, robot.receive, facts(), tcp=([0, 0, 0.15], [1, 0, 0, 0]), watchdog_hz=10.0)
        ur.prepare([])
        names = robot.names()
        self.assertEqual(names[:4], ["setTcp", "zeroFtSensor", "isPoseWithinSafetyLimits", "setWatchdog"])
        self.assertEqual(robot.calls[3][1], (10.0,))
        time.sleep(0.12)
        kicks = robot.names().count("kickWatchdog")
        self.assertGreaterEqual(kicks, 2, "the watchdog is kicked while the session lives")
        ur.end_session("test")
        time.sleep(0.12)
        after = robot.names().count("kickWatchdog")
        time.sleep(0.12)
        self.assertEqual(robot.names().count("kickWatchdog"), after, "no kicks once the session ended")

    def test_move_to_is_one_asynchronous_moveL_polled_until_done(self):
        robot = FakeRobot()
        backend(robot).move_to(([0.4, 0.1, 0.2], [0.0, 1.0, 0.0, 0.0]), 0.1, CancelToken())
        movel = [args for name, args in robot.calls if name == "moveL"]
        self.assertEqual(len(movel), 1)
        target, speed, acceleration, asynchronous = movel[0]
        self.assertEqual(target[:3], [0.4, 0.1, 0.2])
        self.assertAlmostEqual(target[3], 3.14159265, places=6)
        self.assertEqual((speed, asynchronous), (0.1, True))
        self.assertEqual(robot.names().count("getAsyncOperationProgress"), 3)
        self.assertNotIn("stopL", robot.names())

    def test_a_cancelled_move_to_calls_stopL(self):
        robot = FakeRobot()
        robot.async_polls = -100
        token = CancelToken()
        robot.on_cycle = None
        threading.Timer(0.01, token.cancel).start()
        ur = URBackend(robot.control, robot.receive, facts(), sleep=time.sleep)
        with self.assertRaises(CellError) as raised:
            ur.move_to(([0.4, 0.1, 0.2], [0.0, 1.0, 0.0, 0.0]), 0.1, token)
        self.assertEqual(raised.exception.kind, "cancelled")
        self.assertEqual(robot.names()[-1], "stopL")

    def test_a_guarded_move_is_speedL_until_the_force_and_reports_the_detecting_sample(self):
        robot = FakeRobot()
        outcome = backend(robot).guarded_move(guarded(), CancelToken())
        names = robot.names()
        self.assertEqual(names[0], "zeroFtSensor")
        self.assertLess(names.index("zeroFtSensor"), names.index("speedL"))
        self.assertEqual(robot.calls[names.index("speedL")][1][0], [0.0, 0.0, -0.01, 0.0, 0.0, 0.0])
        self.assertEqual(names[-1], "speedStop")
        self.assertEqual(outcome["kind"], "contact")
        self.assertEqual(outcome["base_from_tool"]["xyz_m"], robot.poses_read[-1][:3])
        self.assertGreater(outcome["wrench"]["force_n"][2] * -1, 5.0, "the tool frame's z points down")
        self.assertAlmostEqual(outcome["travelled_m"], 0.15 - robot.poses_read[-1][2], places=9)

    def test_a_guarded_move_stops_the_robot_on_an_error(self):
        robot = FakeRobot()
        robot.fail["getActualTCPForce"] = 3
        with self.assertRaises(RuntimeError):
            backend(robot).guarded_move(guarded(), CancelToken())
        self.assertEqual(robot.names()[-1], "speedStop")

    def test_a_compliant_path_is_forceMode_on_the_press_axis_and_servoL_along_the_path(self):
        robot = FakeRobot()
        robot.pose[2] = SURFACE_Z
        outcome = backend(robot).follow_compliant(path(), DROP, CancelToken())
        names = robot.names()
        self.assertEqual(names[0], "zeroFtSensor")
        frame, selection, wrench, kind, limits = robot.calls[names.index("forceMode")][1]
        self.assertEqual((frame, selection, wrench, kind), ([0.0] * 6, [0, 0, 1, 0, 0, 0], [0.0, 0.0, -10.0, 0.0, 0.0, 0.0], 2))
        self.assertLess(names.index("forceMode"), names.index("servoL"))
        self.assertEqual(names[-2:], ["servoStop", "forceModeStop"])
        self.assertEqual(outcome["kind"], "stopped")
        self.assertEqual(outcome["reason"]["kind"], "depth_drop")
        y = outcome["base_from_tool"]["xyz_m"][1]
        self.assertLess(abs(y - HOLE_XY[1]), 0.0005, "it stopped over the hole")

    def test_forceModeStop_follows_every_forceMode_also_on_an_error(self):
        robot = FakeRobot()
        robot.pose[2] = SURFACE_Z
        robot.fail["servoL"] = 5
        with self.assertRaises(RuntimeError):
            backend(robot).follow_compliant(path(), DROP, CancelToken())
        names = robot.names()
        self.assertEqual(names.count("forceMode"), names.count("forceModeStop"))
        self.assertEqual(names[-1], "forceModeStop")
        self.assertIsNone(robot.force_mode)

    def test_forceModeStop_follows_a_cancel(self):
        robot = FakeRobot()
        robot.pose[2] = SURFACE_Z
        token = CancelToken()
        cycles = []
        robot.on_cycle = lambda: (cycles.append(1), len(cycles) == 20 and token.cancel())
        with self.assertRaises(CellError) as raised:
            backend(robot).follow_compliant(path(to_y=-0.05), DROP, token)
        self.assertEqual(raised.exception.kind, "cancelled")
        self.assertEqual(robot.names()[-1], "forceModeStop")
        self.assertIsNone(robot.force_mode)

    def test_forceModeStop_follows_a_lost_lease_within_250_ms(self):
        robot = FakeRobot(realtime=True)
        robot.pose[2] = SURFACE_Z
        ur = URBackend(robot.control, robot.receive, facts())
        server = Server(ur, "127.0.0.1:0", ServeOptions(), log=lambda m: None)
        server.start()
        self.addCleanup(server.close)
        client = Client(server.address)
        client.start_heartbeat()
        self.assertIsNone(client.request("prepare", {"parts": []})["ok"])
        client.send({"id": 50, "op": "follow_compliant", "args": {"path": path(to_y=-0.05, speed=0.001), "stop": DROP}})
        deadline = time.monotonic() + 2
        while robot.force_mode is None and time.monotonic() < deadline:
            time.sleep(0.001)
        self.assertEqual(robot.force_mode, -10.0)
        client.stop_heartbeat()
        silent = time.monotonic()
        while robot.force_mode is not None and time.monotonic() - silent < 2:
            time.sleep(0.001)
        elapsed = time.monotonic() - silent
        self.assertIsNone(robot.force_mode)
        self.assertLess(elapsed, 0.25 + 0.05, "the last heartbeat went out up to 50 ms before")
        names = robot.names()
        self.assertEqual(names.count("forceMode"), 1)
        self.assertIn("forceModeStop", names[names.index("forceMode"):])
        client.close()


if __name__ == "__main__":
    unittest.main()
