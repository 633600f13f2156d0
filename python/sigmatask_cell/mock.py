"""A mock backend: a kinematic arm, a camera that reports pose estimates with
a stated covariance, a force sensor with a spring contact against the table,
the parts' top faces, their pins and their holes, and a parallel gripper.

Seeded and deterministic. Its clock is simulated (it advances by each
motion's duration) unless ``realtime`` is set, in which case motions also
take that long in wall time (for tests of the lease).

    python3 -m sigmatask_cell.mock --listen 127.0.0.1:0 --token-file PATH

prints ``listening on HOST:PORT`` as its first line, as ``sigmatask serve``
does.
"""

import math
import random
import sys
import time

from . import protocol
from .backend import Backend, find_stop, stop_timeout
from .protocol import CellError, compose, inverse, quat_multiply, quat_rotate, rotvec_to_quat

# The camera: 1 m from the parts, looking down at 45° (its z axis towards the table).
CAMERA_POSE = ([1.2, 0.0, 0.5], [0.3826834, 0.0, -0.9238795, 0.0])
CAMERA_NOISE = {"lateral_sigma_m": 0.0004, "depth_sigma_m": 0.0016, "rotation_sigma_rad": [0.005, 0.005, 0.003]}
STIFFNESS_N_M = 20000.0
DT_S = 0.002


def facts():
    """The mock cell's description (a sigmatask cell description as JSON)."""
    return {
        "name": "the Python mock cell",
        "robot": {"position_sigma_m": 0.0003},
        "gripper": {"max_opening_m": 0.085, "min_force_n": 20.0, "max_force_n": 235.0, "width_sigma_m": 0.0002},
        "force_sensor": {"max_force_n": 65.0, "max_torque_nm": 5.0, "force_sigma_n": 0.05},
        "limits": {"max_force_n": 40.0, "max_speed_m_s": 0.25, "max_search_radius_m": 0.03},
        "camera": [{
            "name": "camera",
            "base_from_camera": protocol.pose_to(*CAMERA_POSE),
            "sigma_rot_rad": [0.001, 0.001, 0.001],
            "sigma_trans_m": [0.001, 0.001, 0.001],
            "noise": CAMERA_NOISE,
        }],
    }


class MockBackend(Backend):
    clock = "simulated"
    control_rate_hz = 1.0 / DT_S

    def __init__(self, seed=0, realtime=False):
        self.seed = seed
        self.realtime = realtime
        self.rng = random.Random(seed)
        self.t = 0.0
        self.tool = ([0.5, 0.0, 0.4], [0.0, 1.0, 0.0, 0.0])  # z down
        self.parts = {}
        self.truths = {}
        self.held = None
        self.probe = False
        self.pressing = 0.0
        self.stops = 0

    def facts(self):
        return facts()

    def now(self):
        return self.t

    def start_session(self, seed):
        self.rng = random.Random(self.seed if seed is None else seed)

    def stop(self):
        self.pressing = 0.0
        self.stops += 1

    def _tick(self, cancel):
        if cancel.is_cancelled():
            self.pressing = 0.0
            raise CellError.cancelled()
        self.t += DT_S
        if self.realtime:
            time.sleep(DT_S)

    # The world.

    def prepare(self, parts):
        self.parts = {p["name"]: p for p in parts}
        self.truths = {}
        self.held = None
        for i, p in enumerate(parts):
            yaw = self.rng.gauss(0.0, math.radians(1.0))
            xy = [0.55 + 0.15 * i + self.rng.gauss(0, 0.002), self.rng.gauss(0, 0.002)]
            self.truths[p["name"]] = ([xy[0], xy[1], p["size_m"][2] / 2], [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
        return None

    def _part_pose(self, name):
        if self.held and self.held[0] == name:
            return compose(self.tool, self.held[1])
        return self.truths[name]

    def height(self, x, y):
        """The top of what is under (x, y): the table, a part's face, a pin, a hole's bottom."""
        top = 0.0
        for name, part in self.parts.items():
            if self.held and self.held[0] == name:
                continue
            t, q = self._part_pose(name)
            local = quat_rotate(protocol.quat_conjugate(q), [x - t[0], y - t[1], 0.0])
            sx, sy, sz = part["size_m"]
            z = t[2] + sz / 2
            inside = abs(local[0]) <= sx / 2 and abs(local[1]) <= sy / 2
            for f in part.get("features", []):
                dx, dy = local[0] - f["position_m"][0], local[1] - f["position_m"][1]
                near = math.hypot(dx, dy) <= f["radius_m"]
                if near and f["shape"] == "hole" and f["position_m"][2] > 0:
                    z -= f["length_m"]
                if near and f["shape"] == "pin" and f["position_m"][2] > 0:
                    top = max(top, t[2] + f["position_m"][2] + f["length_m"])
            if inside:
                top = max(top, z)
        return top

    def _force(self, tip):
        penetration = self.height(tip[0], tip[1]) - tip[2]
        return max(0.0, penetration) * STIFFNESS_N_M

    def _wrench(self, fz):
        noise = [self.rng.gauss(0, 0.05) for _ in range(3)]
        base = [noise[0], noise[1], fz + noise[2]]
        tool = quat_rotate(protocol.quat_conjugate(self.tool[1]), base)
        return {"force_n": tool, "torque_nm": [0.0, 0.0, 0.0]}

    # The ops.

    def observe(self, camera, part, hint):
        if camera != "camera":
            raise CellError.not_supported("a camera named `%s`" % camera)
        name = part["name"]
        if name not in self.truths:
            raise CellError.device("`%s` was not prepared" % name)
        t, q = inverse(CAMERA_POSE)
        camera_from_part = compose((t, q), self._part_pose(name))
        n = CAMERA_NOISE
        sigma_t = [n["lateral_sigma_m"], n["lateral_sigma_m"], n["depth_sigma_m"]]
        sigma_r = n["rotation_sigma_rad"]
        dt = [self.rng.gauss(0, s) for s in sigma_t]
        dr = [self.rng.gauss(0, s) for s in sigma_r]
        xyz = [camera_from_part[0][i] + dt[i] for i in range(3)]
        quat = quat_multiply(rotvec_to_quat(dr), camera_from_part[1])
        self.t += 0.5
        diag = lambda s: [[s[0] ** 2, 0, 0], [0, s[1] ** 2, 0], [0, 0, s[2] ** 2]]
        return {"kind": "pose", "camera_from_part": protocol.pose_to(xyz, quat),
                "cov_rot_rad2": diag(sigma_r), "cov_trans_m2": diag(sigma_t)}

    def move_to(self, pose, speed, cancel):
        start = self.tool[0]
        goal = pose[0]
        distance = math.dist(start, goal)
        steps = max(1, int(distance / (speed * DT_S)))
        for i in range(1, steps + 1):
            self._tick(cancel)
            s = i / steps
            self.tool = ([start[k] + s * (goal[k] - start[k]) for k in range(3)], pose[1])
        return None

    def guarded_move(self, motion, cancel):
        d = motion["direction"]
        threshold = find_stop(motion["stop"], "force_above")
        threshold = threshold["newtons"] if threshold else float("inf")
        timeout = stop_timeout(motion["stop"])
        start = list(self.tool[0])
        travelled, elapsed = 0.0, 0.0
        step = motion["speed_m_s"] * DT_S
        while travelled < motion["travel_m"]:
            self._tick(cancel)
            elapsed += DT_S
            travelled = min(motion["travel_m"], travelled + step)
            tip = [start[k] + d[k] * travelled for k in range(3)]
            self.tool = (tip, self.tool[1])
            fz = self._force(tip)
            if -fz * d[2] > threshold:
                return {"kind": "contact", "base_from_tool": protocol.pose_to(*self.tool),
                        "wrench": self._wrench(fz), "travelled_m": travelled}
            if timeout is not None and elapsed >= timeout:
                raise CellError("timeout", after=elapsed, limit=timeout)
        return {"kind": "no_contact", "base_from_tool": protocol.pose_to(*self.tool)}

    def follow_compliant(self, path, stop, cancel):
        axis = path["press_axis"]
        if abs(axis[2] + 1.0) > 1e-6:
            raise CellError.not_supported("pressing along an axis other than the base's −z")
        force = path["press_force_n"]
        drop = find_stop(stop, "depth_drop")
        band = find_stop(stop, "force_band")
        timeout = stop_timeout(stop)
        waypoints = path["waypoints_m"]
        self.pressing = force
        try:
            here = list(self.tool[0][:2])
            start_height = self.height(*here)
            elapsed, in_band = 0.0, 0.0
            for index, goal in enumerate(waypoints):
                while math.dist(here, goal[:2]) > 1e-9:
                    self._tick(cancel)
                    elapsed += DT_S
                    step = min(path["speed_m_s"] * DT_S, math.dist(here, goal[:2]))
                    direction = [(goal[k] - here[k]) / math.dist(here, goal[:2]) for k in range(2)]
                    here = [here[k] + step * direction[k] for k in range(2)]
                    h = self.height(*here)
                    self.tool = ([here[0], here[1], h - force / STIFFNESS_N_M], self.tool[1])
                    if drop and start_height - h >= drop["metres"]:
                        return self._stopped(index, force, {"kind": "depth_drop", "metres": start_height - h})
                    if band and band["min_n"] <= force <= band["max_n"]:
                        in_band += DT_S
                        if in_band >= band["hold_s"]:
                            return self._stopped(index, force, {"kind": "force_band"})
                    if timeout is not None and elapsed >= timeout:
                        return self._stopped(index, force, {"kind": "timeout", "seconds": elapsed})
            return {"kind": "completed", "base_from_tool": protocol.pose_to(*self.tool)}
        finally:
            self.pressing = 0.0

    def _stopped(self, index, force, reason):
        return {"kind": "stopped", "at_index": index, "base_from_tool": protocol.pose_to(*self.tool),
                "wrench": self._wrench(force), "reason": reason}

    def tool_pose(self):
        return protocol.pose_to(*self.tool)

    def open_gripper(self, width):
        if self.held:
            name = self.held[0]
            t, q = self._part_pose(name)
            self.truths[name] = ([t[0], t[1], self.parts[name]["size_m"][2] / 2], q)
            self.held = None
        self.t += 1.0
        return None

    def close_gripper(self, speed, force):
        self.t += 1.0
        tip = self.tool[0]
        for name, part in self.parts.items():
            t, q = self.truths[name]
            if math.hypot(tip[0] - t[0], tip[1] - t[1]) < 0.01 and abs(tip[2] - t[2]) < part["size_m"][2] / 2:
                self.held = (name, compose(inverse(self.tool), (t, q)))
                width = min(part["size_m"][:2]) + self.rng.gauss(0, 0.0002)
                return {"kind": "holding", "width_m": width}
        return {"kind": "empty", "width_m": 0.0}

    def deploy_probe(self, deployed):
        self.probe = deployed
        return None

    def truth(self, of, name):
        if of == "part_in_base" and name in self.truths:
            return protocol.pose_to(*self._part_pose(name))
        if of == "part_in_gripper" and self.held and self.held[0] == name:
            return protocol.pose_to(*self.held[1])
        if of == "camera_in_base" and name == "camera":
            return protocol.pose_to(*CAMERA_POSE)
        return None


def main(argv=None):
    from .server import main as serve
    return serve(lambda args: MockBackend(seed=args.seed or 0), argv, description=__doc__)


if __name__ == "__main__":
    sys.exit(main())
