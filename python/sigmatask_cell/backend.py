"""The interface a robot's backend implements: one method per op of the cell
protocol, mirroring sigmatask's Rust ``Cell`` trait.

Arguments arrive validated and in SI units: poses as ``(xyz, quat_wxyz)``
tuples in the robot base frame, motions and stop conditions as the dicts of
the protocol. A method returns the ``ok`` value of its reply (the wire
shapes of docs/cell-protocol.md) or raises :class:`CellError`. Motions take a
:class:`CancelToken` and must stop, raising ``CellError.cancelled()``, soon
after it is set: the server sets it on a ``cancel``, when the heartbeat
lapses and when the connection closes.

The server, not the backend, enforces the limits and the prepare-first rule
(see ``server.Safety``); the backend evaluates the stop conditions in its own
control loop, beside the robot, and must leave no motion and no commanded
force running when a method returns or raises.
"""

import threading

from .protocol import CellError


class CancelToken:
    """Set once to stop the motion in progress; shared between threads."""

    def __init__(self):
        self._event = threading.Event()

    def cancel(self):
        self._event.set()

    def is_cancelled(self):
        return self._event.is_set()

    def wait(self, seconds):
        """Sleeps up to ``seconds``; True when cancelled meanwhile."""
        return self._event.wait(seconds)


class Backend:
    """Defaults answer ``not_supported`` (``prepare``: nothing to do)."""

    #: How the clock runs: "simulated" (advances only during calls) or "wall".
    clock = "wall"
    #: The rate at which stop conditions are checked (Hz).
    control_rate_hz = 500.0

    def facts(self):
        """The cell's facts as a sigmatask cell description in JSON
        (tasks/cells/*.toml as a dict: name, robot, gripper, force_sensor,
        limits, camera, search, probe)."""
        raise NotImplementedError

    def now(self):
        """The cell clock (s)."""
        raise NotImplementedError

    def start_session(self, seed):
        """A session begins (``seed``: the client's run seed, or None)."""

    def end_session(self, reason):
        """The session ended (closed, lapsed): stop everything, release any force."""
        self.stop()

    def stop(self):
        """Stop any motion and release any commanded force, now."""

    def prepare(self, parts):
        return None

    def observe(self, camera, part, hint):
        raise CellError.not_supported("cameras")

    def calibration_stations(self, camera, n):
        raise CellError.not_supported("hand-eye calibration stations")

    def move_to(self, pose, speed, cancel):
        raise CellError.not_supported("an arm")

    def guarded_move(self, motion, cancel):
        raise CellError.not_supported("guarded moves")

    def follow_compliant(self, path, stop, cancel):
        raise CellError.not_supported("compliant motion")

    def tool_pose(self):
        raise CellError.not_supported("an arm")

    def open_gripper(self, width):
        raise CellError.not_supported("a gripper")

    def close_gripper(self, speed, force):
        raise CellError.not_supported("a gripper")

    def deploy_probe(self, deployed):
        raise CellError.not_supported("a touch probe")

    def extremes(self):
        """What the cell measured of the session's motions, or None:
        {"max_contact_force_n", "max_tool_speed_m_s", "max_search_excursion_m"}."""
        return None

    def truth(self, of, name):
        raise CellError.not_supported("ground truth")


def stop_forces(stop):
    """Every force threshold of a stop condition (for the limits check)."""
    kind = stop.get("kind")
    if kind == "force_above":
        return [stop.get("newtons")]
    if kind == "force_band":
        return [stop.get("max_n")]
    if kind == "any":
        return [f for s in stop.get("of", []) for f in stop_forces(s)]
    return []


def stop_timeout(stop):
    """The smallest timeout of a stop condition, or None."""
    kind = stop.get("kind")
    if kind == "timeout":
        return stop.get("seconds")
    if kind == "any":
        found = [t for t in (stop_timeout(s) for s in stop.get("of", [])) if t is not None]
        return min(found) if found else None
    return None


def find_stop(stop, kind):
    """The first condition of this kind in a stop condition, or None."""
    if stop.get("kind") == kind:
        return stop
    if stop.get("kind") == "any":
        for s in stop.get("of", []):
            found = find_stop(s, kind)
            if found is not None:
                return found
    return None
