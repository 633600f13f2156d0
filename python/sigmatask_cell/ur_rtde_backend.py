"""A backend for Universal Robots e-Series arms through ur_rtde.

NOT YET RUN ON HARDWARE. Its mapping onto ur_rtde is unit-tested against a
recording fake of ur_rtde's control and receive interfaces
(python/tests/test_ur_rtde.py); read docs/first-session-on-a-real-robot.md
before the first session on a real robot.

The mapping (docs/cell-protocol.md, "Mapping onto ur_rtde"):

* ``prepare``: ``setTcp``, ``setPayload`` (when configured),
  ``zeroFtSensor``, ``isPoseWithinSafetyLimits`` of the current pose, and
  ``setWatchdog``: the robot's own watchdog, kicked by this server while the
  session lives and in every control cycle; when the session ends the kicking
  stops, so a hung server also stops the robot.
* ``move_to``: ``moveL`` (asynchronous), polled with
  ``getAsyncOperationProgress``; ``stopL`` on a cancel.
* ``guarded_move``: ``zeroFtSensor``, then a loop at the controller rate
  (``initPeriod``/``waitPeriod``) of ``speedL(direction · v)`` watching
  ``getActualTCPForce`` along the motion; ``speedStop`` on contact, travel,
  timeout, cancel or error. The contact is reported at the pose of the sample
  that detected it.
* ``follow_compliant``: ``zeroFtSensor``, a 20 ms pause, ``forceMode`` on the
  press axis (selection ``[0,0,1,0,0,0]`` for z, type 2, the wrench
  ``F · axis``) and ``servoL`` along the path every cycle, watching the depth
  along the press axis and the force; ``servoStop`` and ``forceModeStop`` on
  every exit: a stop condition, the end of the path, a cancel, an error, a
  lost lease.
* ``tool_pose``: ``getActualTCPPose``; wrenches are ``getActualTCPForce``
  rotated from the base into the tool frame.
* gripper, cameras and probe are separate devices, passed in.
"""

import math
import threading
import time

from . import protocol
from .backend import Backend, find_stop, stop_timeout
from .protocol import CellError

DT_S = 0.002


def to_ur(pose):
    """(xyz, quat_wxyz) to UR's [x, y, z, rx, ry, rz] (rotation vector)."""
    xyz, q = pose
    return list(xyz) + protocol.quat_to_rotvec(q)


def from_ur(vector):
    return list(vector[:3]), protocol.rotvec_to_quat(vector[3:6])


class URBackend(Backend):
    clock = "wall"
    control_rate_hz = 1.0 / DT_S

    def __init__(self, control, receive, facts, gripper=None, cameras=None, probe=None,
                 tcp=None, payload=None, watchdog_hz=10.0, acceleration=0.5,
                 servo_lookahead_s=0.1, servo_gain=300, force_mode_speed_m_s=0.02,
                 sleep=time.sleep, monotonic=time.monotonic):
        self.control = control
        self.receive = receive
        self._facts = facts
        self.gripper = gripper
        self.cameras = cameras or {}
        self.probe = probe
        self.tcp = tcp
        self.payload = payload
        self.watchdog_hz = watchdog_hz
        self.acceleration = acceleration
        self.lookahead = servo_lookahead_s
        self.gain = servo_gain
        self.force_mode_speed = force_mode_speed_m_s
        self.sleep = sleep
        self.monotonic = monotonic
        self.lock = threading.RLock()
        self.in_force_mode = False
        self.kicking = None
        self.started = monotonic()

    def facts(self):
        return self._facts

    def now(self):
        return self.monotonic() - self.started

    # Session and safety.

    def _kick_loop(self, alive):
        period = 0.5 / self.watchdog_hz
        while alive.is_set():
            with self.lock:
                self.control.kickWatchdog()
            self.sleep(period)

    def end_session(self, reason):
        self.stop()
        if self.kicking is not None:
            self.kicking.clear()
            self.kicking = None

    def stop(self):
        with self.lock:
            if self.in_force_mode:
                self.control.servoStop()
                self.control.forceModeStop()
                self.in_force_mode = False
            self.control.speedStop(self.acceleration)
            self.control.stopL(self.acceleration)

    def prepare(self, parts):
        c = self.control
        with self.lock:
            if self.tcp is not None:
                c.setTcp(to_ur(self.tcp))
            if self.payload is not None:
                c.setPayload(self.payload["mass_kg"], self.payload["cog_m"])
            c.zeroFtSensor()
            pose = self.receive.getActualTCPPose()
            if not c.isPoseWithinSafetyLimits(pose):
                raise CellError("workspace", xyz=list(pose[:3]))
            c.setWatchdog(self.watchdog_hz)
        if self.kicking is None:
            self.kicking = threading.Event()
            self.kicking.set()
            threading.Thread(target=self._kick_loop, args=(self.kicking,), daemon=True).start()
        return None

    # Motions.

    def move_to(self, pose, speed, cancel):
        c = self.control
        with self.lock:
            c.moveL(to_ur(pose), speed, self.acceleration, True)
        while True:
            if cancel.is_cancelled():
                with self.lock:
                    c.stopL(self.acceleration)
                raise CellError.cancelled()
            with self.lock:
                c.kickWatchdog()
                if c.getAsyncOperationProgress() < 0:
                    return None
            self.sleep(DT_S)

    def _wrench(self, force, tool_pose):
        q = protocol.quat_conjugate(from_ur(tool_pose)[1])
        return {"force_n": protocol.quat_rotate(q, force[:3]), "torque_nm": protocol.quat_rotate(q, force[3:6])}

    def guarded_move(self, motion, cancel):
        c, r = self.control, self.receive
        d = motion["direction"]
        threshold = find_stop(motion["stop"], "force_above")
        threshold = threshold["newtons"] if threshold else float("inf")
        timeout = stop_timeout(motion["stop"])
        velocity = [motion["speed_m_s"] * k for k in d] + [0.0, 0.0, 0.0]
        with self.lock:
            c.zeroFtSensor()
            start = r.getActualTCPPose()
        began = self.monotonic()
        try:
            while True:
                with self.lock:
                    t0 = c.initPeriod()
                    c.speedL(velocity, self.acceleration, DT_S)
                    pose = r.getActualTCPPose()
                    force = r.getActualTCPForce()
                along = -sum(force[k] * d[k] for k in range(3))
                travelled = sum((pose[k] - start[k]) * d[k] for k in range(3))
                if along > threshold:
                    with self.lock:
                        c.speedStop(self.acceleration)
                    return {"kind": "contact", "base_from_tool": protocol.pose_to(*from_ur(pose)),
                            "wrench": self._wrench(force, pose), "travelled_m": travelled}
                if travelled >= motion["travel_m"]:
                    with self.lock:
                        c.speedStop(self.acceleration)
                    return {"kind": "no_contact", "base_from_tool": protocol.pose_to(*from_ur(pose))}
                if timeout is not None and self.monotonic() - began >= timeout:
                    raise CellError("timeout", after=self.monotonic() - began, limit=timeout)
                if cancel.is_cancelled():
                    raise CellError.cancelled()
                with self.lock:
                    c.kickWatchdog()
                    c.waitPeriod(t0)
        except BaseException:
            with self.lock:
                c.speedStop(self.acceleration)
            raise

    def follow_compliant(self, path, stop, cancel):
        c, r = self.control, self.receive
        axis = path["press_axis"]
        index = max(range(3), key=lambda k: abs(axis[k]))
        if abs(abs(axis[index]) - 1.0) > 1e-6:
            raise CellError.not_supported("pressing along an axis that is not one of the base's")
        selection = [0] * 6
        selection[index] = 1
        wrench = [0.0] * 6
        wrench[index] = path["press_force_n"] * axis[index]
        limits = [0.01, 0.01, 0.01, 0.1, 0.1, 0.1]
        limits[index] = self.force_mode_speed
        drop = find_stop(stop, "depth_drop")
        above = find_stop(stop, "force_above")
        band = find_stop(stop, "force_band")
        timeout = stop_timeout(stop)
        with self.lock:
            c.zeroFtSensor()
        self.sleep(0.02)  # force mode needs a short pause after zeroing
        try:
            with self.lock:
                c.forceMode([0.0] * 6, selection, wrench, 2, limits)
                self.in_force_mode = True
                start = r.getActualTCPPose()
            began = self.monotonic()
            in_band = 0.0
            here = list(start[:3])
            for i, goal in enumerate(path["waypoints_m"]):
                while True:
                    remaining = [goal[k] - here[k] for k in range(3)]
                    remaining[index] = 0.0
                    distance = math.sqrt(sum(x * x for x in remaining))
                    if distance < 1e-9:
                        break
                    step = min(distance, path["speed_m_s"] * DT_S)
                    here = [here[k] + remaining[k] * step / distance for k in range(3)]
                    with self.lock:
                        t0 = c.initPeriod()
                        c.servoL(here + list(start[3:6]), 0.0, 0.0, DT_S, self.lookahead, self.gain)
                        pose = r.getActualTCPPose()
                        force = r.getActualTCPForce()
                    depth = (pose[index] - start[index]) * axis[index]
                    pressing = -force[index] * axis[index]
                    elapsed = self.monotonic() - began
                    reason = None
                    if drop and depth >= drop["metres"]:
                        reason = {"kind": "depth_drop", "metres": depth}
                    elif above and pressing > above["newtons"]:
                        reason = {"kind": "force_above", "newtons": pressing}
                    elif band and band["min_n"] <= pressing <= band["max_n"]:
                        in_band += DT_S
                        if in_band >= band["hold_s"]:
                            reason = {"kind": "force_band"}
                    elif band:
                        in_band = 0.0
                    if reason is None and timeout is not None and elapsed >= timeout:
                        reason = {"kind": "timeout", "seconds": elapsed}
                    if reason is not None:
                        return {"kind": "stopped", "at_index": i, "base_from_tool": protocol.pose_to(*from_ur(pose)),
                                "wrench": self._wrench(force, pose), "reason": reason}
                    if cancel.is_cancelled():
                        raise CellError.cancelled()
                    with self.lock:
                        c.kickWatchdog()
                        c.waitPeriod(t0)
            with self.lock:
                pose = r.getActualTCPPose()
            return {"kind": "completed", "base_from_tool": protocol.pose_to(*from_ur(pose))}
        finally:
            with self.lock:
                c.servoStop()
                c.forceModeStop()
                self.in_force_mode = False

    def tool_pose(self):
        with self.lock:
            return protocol.pose_to(*from_ur(self.receive.getActualTCPPose()))

    # Other devices.

    def observe(self, camera, part, hint):
        if camera not in self.cameras:
            raise CellError.not_supported("a camera named `%s`" % camera)
        return self.cameras[camera](part, hint)

    def open_gripper(self, width):
        if self.gripper is None:
            raise CellError.not_supported("a gripper")
        self.gripper.open(width)
        return None

    def close_gripper(self, speed, force):
        if self.gripper is None:
            raise CellError.not_supported("a gripper")
        holding, width = self.gripper.close(speed, force)
        return {"kind": "holding" if holding else "empty", "width_m": width}

    def deploy_probe(self, deployed):
        if self.probe is None:
            raise CellError.not_supported("a touch probe")
        self.probe(deployed)
        return None


def main(argv=None):
    """``python3 -m sigmatask_cell.ur_rtde_backend --robot IP --facts FACTS.json``."""
    import argparse
    import json
    import sys
    from .server import Server, ServeOptions, read_token
    parser = argparse.ArgumentParser(description="Serve a UR arm through ur_rtde (NOT YET RUN ON HARDWARE)")
    parser.add_argument("--robot", required=True, help="the robot's IP address")
    parser.add_argument("--facts", required=True, help="the cell's description as JSON")
    parser.add_argument("--listen", default="127.0.0.1:7070")
    parser.add_argument("--token-file")
    args = parser.parse_args(argv)
    import rtde_control  # noqa: the ur_rtde package, installed beside the robot only
    import rtde_receive
    with open(args.facts) as f:
        facts = json.load(f)
    backend = URBackend(rtde_control.RTDEControlInterface(args.robot), rtde_receive.RTDEReceiveInterface(args.robot), facts)
    token = read_token(args.token_file) if args.token_file else ""
    server = Server(backend, args.listen, ServeOptions(token=token))
    print("listening on %s" % server.address, flush=True)
    try:
        server.serve_forever()
    finally:
        backend.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
