"""The server: sessions, the safety contract, and dispatch onto a Backend.

Safety lives here, whatever the client does:

* the first line must be a ``hello`` with the right token (compared in
  constant time); nothing else is read before it;
* one session at a time: a second client is told ``busy:`` and closed;
* every call but ``prepare`` is refused until a ``prepare`` succeeded in this
  session, so a session lost mid-motion leaves the cell unprepared;
* speeds and forces beyond the cell's limits are refused (not clamped) with
  their numbers, before the backend sees them;
* a watchdog cancels the running motion and calls ``Backend.end_session``
  (stop, release force) when nothing was heard for the lease (200 ms by
  default, checked every 5 ms), and at once when the connection closes.
"""

import json
import socket
import sys
import threading
import time
import queue

from . import protocol
from .backend import CancelToken, stop_forces
from .protocol import CellError


class ServeOptions:
    def __init__(self, token="", truth=False, heartbeat_ms=50, lease_ms=200,
                 hello_timeout_s=5.0, max_request_bytes=protocol.MAX_REQUEST_BYTES):
        self.token = token
        self.truth = truth
        self.heartbeat_ms = heartbeat_ms
        self.lease_ms = lease_ms
        self.hello_timeout_s = hello_timeout_s
        self.max_request_bytes = max_request_bytes


class Safety:
    """The limits and the prepare-first rule, checked before the backend."""

    MOTIONS = ("move_to", "guarded_move", "follow_compliant")

    def __init__(self, facts):
        limits = facts.get("limits", {})
        self.max_force = float(limits.get("max_force_n", 40.0))
        self.max_speed = float(limits.get("max_speed_m_s", 0.25))
        gripper = facts.get("gripper", {})
        self.max_grip_force = float(gripper.get("max_force_n", 235.0))
        self.max_opening = float(gripper["max_opening_m"])
        self.prepared = False

    def speed(self, commanded):
        if not (0.0 < commanded <= self.max_speed):
            raise CellError("speed_limit", commanded=commanded, limit=self.max_speed)

    def force(self, commanded, limit):
        if not commanded <= limit:
            raise CellError("force_limit", measured=commanded, limit=limit)

    def check(self, op, args):
        if op != "prepare" and not self.prepared:
            raise CellError.device("refused by the server's safety layer: the cell is not prepared in this session (`prepare` first)")
        if op == "move_to":
            self.speed(args["speed_m_s"])
        elif op == "guarded_move":
            motion = args["motion"]
            self.speed(motion["speed_m_s"])
            if not motion["travel_m"] > 0:
                raise CellError.device("refused by the server's safety layer: a guarded move's travel must be positive")
            for f in stop_forces(motion["stop"]):
                self.force(f, self.max_force)
        elif op == "follow_compliant":
            self.speed(args["path"]["speed_m_s"])
            self.force(args["path"]["press_force_n"], self.max_force)
            for f in stop_forces(args["stop"]):
                self.force(f, self.max_force)
        elif op == "close_gripper":
            if not args["speed_m_s"] > 0:
                raise CellError.device("refused by the server's safety layer: the gripper's speed must be positive")
            self.force(args["force_n"], self.max_grip_force)
        elif op == "open_gripper":
            if not 0 <= args["width_m"] <= self.max_opening:
                raise CellError.device("refused by the server's safety layer: an opening of %s m (the gripper opens to %s m)" % (args["width_m"], self.max_opening))


def validate_stop(stop, depth=0):
    if depth > 16 or not isinstance(stop, dict):
        raise CellError.protocol("a stop condition is an object with a `kind`")
    kind = stop.get("kind")
    fields = {"force_above": ["newtons"], "depth_drop": ["metres"], "force_band": ["min_n", "max_n", "hold_s"],
              "timeout": ["seconds"], "any": ["of"]}
    if kind not in fields:
        raise CellError.protocol("unknown stop condition `%s`" % kind)
    if kind == "any":
        if not isinstance(stop.get("of"), list):
            raise CellError.protocol("`any` needs `of`, a list")
        for s in stop["of"]:
            validate_stop(s, depth + 1)
    else:
        for key in fields[kind]:
            protocol.number(stop, key, "stop " + kind)


def validate(op, args):
    """Checks an op's arguments; returns them with poses as (xyz, quat) tuples."""
    out = dict(args)
    if op == "prepare":
        if not isinstance(args.get("parts"), list):
            raise CellError.protocol("`prepare`: `parts` must be a list")
    elif op == "observe":
        if not isinstance(args.get("camera"), str) or not isinstance(args.get("part"), dict):
            raise CellError.protocol("`observe` needs `camera` and `part`")
        hint = args.get("hint")
        out["hint"] = None if hint is None else protocol.pose_from(hint, "`observe`.hint")
    elif op == "calibration_stations":
        n = args.get("n")
        if not isinstance(args.get("camera"), str) or isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise CellError.protocol("`calibration_stations` needs `camera` and `n`")
    elif op == "move_to":
        out["base_from_tool"] = protocol.pose_from(protocol.arg(args, "base_from_tool", op), "`move_to`.base_from_tool")
        protocol.number(args, "speed_m_s", op)
    elif op == "guarded_move":
        motion = protocol.arg(args, "motion", op)
        if not isinstance(motion, dict):
            raise CellError.protocol("`guarded_move`.motion is an object")
        motion = dict(motion)
        motion["direction"] = protocol.unit(protocol.vector(motion, "direction", op), "a direction")
        protocol.number(motion, "travel_m", op)
        protocol.number(motion, "speed_m_s", op)
        validate_stop(protocol.arg(motion, "stop", op))
        out["motion"] = motion
    elif op == "follow_compliant":
        path = protocol.arg(args, "path", op)
        if not isinstance(path, dict) or not isinstance(path.get("waypoints_m"), list):
            raise CellError.protocol("`follow_compliant`.path needs `waypoints_m`")
        path = dict(path)
        for w in path["waypoints_m"]:
            if not isinstance(w, list) or len(w) != 3:
                raise CellError.protocol("a waypoint is 3 numbers")
            protocol.finite("a waypoint", w)
        protocol.number(path, "speed_m_s", op)
        protocol.number(path, "press_force_n", op)
        path["press_axis"] = protocol.unit(protocol.vector(path, "press_axis", op), "a press axis")
        validate_stop(protocol.arg(args, "stop", op))
        out["path"] = path
    elif op == "open_gripper":
        protocol.number(args, "width_m", op)
    elif op == "close_gripper":
        protocol.number(args, "speed_m_s", op)
        protocol.number(args, "force_n", op)
    elif op == "deploy_probe":
        if not isinstance(args.get("deployed"), bool):
            raise CellError.protocol("`deploy_probe` needs `deployed`, a boolean")
    elif op == "truth":
        if args.get("of") not in ("part_in_base", "part_in_gripper", "camera_in_base") or not isinstance(args.get("name"), str):
            raise CellError.protocol("`truth` needs `of` and `name`")
    return out


class LineReader:
    """Bounded lines from a socket; an overlong line is skipped whole."""

    def __init__(self, sock):
        self.sock = sock
        self.buffer = b""
        self.skipping = False

    def read_line(self, limit):
        """The next line (bytes, without newline); None at EOF; raises ValueError for an overlong line."""
        while True:
            at = self.buffer.find(b"\n")
            if at >= 0:
                line, self.buffer = self.buffer[:at], self.buffer[at + 1:]
                if self.skipping or len(line) > limit:
                    self.skipping = False
                    raise ValueError("a message longer than %d bytes was skipped" % limit)
                return line.rstrip(b"\r")
            if len(self.buffer) > limit:
                self.buffer = b""
                self.skipping = True
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                return None
            self.buffer += chunk


class Session:
    def __init__(self, server, sock, number, backend):
        self.server = server
        self.sock = sock
        self.number = number
        self.backend = backend
        self.write_lock = threading.Lock()
        self.state = threading.Lock()
        self.current = None  # (id, CancelToken)
        self.heard = time.monotonic()
        self.ended = None
        self.requests = queue.Queue()

    def send(self, data):
        with self.write_lock:
            try:
                self.sock.sendall(data)
            except OSError:
                self.end("the client closed the connection")

    def end(self, reason):
        with self.state:
            if self.ended is None:
                self.ended = reason
            current = self.current
        if current is not None:
            current[1].cancel()

    def refuse(self, request_id, message):
        self.send(protocol.reply_line(request_id, error=CellError.protocol(message)))

    def greet(self, options):
        self.sock.settimeout(options.hello_timeout_s)
        reader = LineReader(self.sock)
        try:
            line = reader.read_line(protocol.MAX_HELLO_BYTES)
        except ValueError:
            self.refuse(None, "the hello is longer than %d bytes" % protocol.MAX_HELLO_BYTES)
            return None, None
        except socket.timeout:
            self.refuse(None, "no hello within %s s" % options.hello_timeout_s)
            return None, None
        if line is None:
            return None, None
        try:
            request_id, op, args = protocol.parse_request(line)
        except CellError as error:
            self.refuse(getattr(error, "request_id", None), "the first message must be `hello`: %s" % error.fields["message"])
            return None, None
        if op != "hello":
            self.refuse(request_id, "the first message must be `hello`, not `%s`" % op)
            return None, None
        token = args.get("token", "")
        if not isinstance(token, str) or not protocol.same_token(options.token, token):
            self.refuse(request_id, "wrong token")
            return None, None
        if args.get("protocol") != protocol.VERSION:
            self.refuse(request_id, "protocol %r is not spoken here (this server speaks %d)" % (args.get("protocol"), protocol.VERSION))
            return None, None
        self.sock.settimeout(None)
        return (request_id, args), reader

    def run(self):
        options = self.server.options
        hello, reader = self.greet(options)
        if hello is None:
            return "refused"
        request_id, args = hello
        seed = args.get("seed")
        try:
            self.backend.start_session(seed)
            facts = self.backend.facts()
        except Exception as error:  # a backend that cannot start answers, never crashes the server
            self.send(protocol.reply_line(request_id, error=CellError.device("the server cannot open its cell: %s" % error)))
            return "the cell could not be opened: %s" % error
        self.safety = Safety(facts)
        limits = facts.get("limits", {})
        welcome = {
            "protocol": protocol.VERSION,
            "server": "sigmatask_cell (Python) %s" % type(self.backend).__name__,
            "session": self.number,
            "capabilities": {
                "cameras": [c["name"] for c in facts.get("camera", [])],
                "gripper": "gripper" in facts,
                "probe": True,
                "limits": {
                    "max_force_n": self.safety.max_force,
                    "max_speed_m_s": self.safety.max_speed,
                    "max_search_radius_m": float(limits.get("max_search_radius_m", 0.03)),
                },
                "control_rate_hz": float(self.backend.control_rate_hz),
                "force_sigma_n": float(facts.get("force_sensor", {}).get("force_sigma_n", 0.025)),
                "clock": self.backend.clock,
                "truth": bool(options.truth),
                "heartbeat_ms": options.heartbeat_ms,
                "lease_ms": options.lease_ms,
                "max_request_bytes": options.max_request_bytes,
            },
            "cell": facts,
        }
        self.send(protocol.reply_line(request_id, ok=welcome, now_s=self.backend.now()))
        self.heard = time.monotonic()
        listener = threading.Thread(target=self.listen, args=(reader, options.max_request_bytes), daemon=True)
        watchdog = threading.Thread(target=self.watch, args=(options.lease_ms / 1000.0,), daemon=True)
        listener.start()
        watchdog.start()
        served = 0
        while True:
            item = self.requests.get()
            if item is None:
                break
            request_id, op, args = item
            token = CancelToken()
            with self.state:
                if self.ended is not None:
                    break
                self.current = (request_id, token)
            try:
                result = self.execute(op, args, token)
                line = protocol.reply_line(request_id, ok=result, now_s=self.backend.now())
            except CellError as error:
                line = protocol.reply_line(request_id, error=error, now_s=self.backend.now())
            except Exception as error:  # a backend bug is a device error, never a dead server
                line = protocol.reply_line(request_id, error=CellError.device("%s: %s" % (type(error).__name__, error)), now_s=self.backend.now())
            with self.state:
                self.current = None
            served += 1
            self.send(line)
            if self.ended is not None:
                break
        self.end("the client closed the connection")
        self.backend.end_session(self.ended)
        return "%s (%d requests served)" % (self.ended, served)

    def listen(self, reader, limit):
        try:
            while True:
                try:
                    line = reader.read_line(limit)
                except ValueError as error:
                    self.heard = time.monotonic()
                    self.refuse(None, str(error))
                    continue
                if line is None:
                    self.end("the client closed the connection")
                    return
                if self.ended is not None:
                    return
                self.heard = time.monotonic()
                if not line.strip():
                    continue
                try:
                    request_id, op, args = protocol.parse_request(line)
                except CellError as error:
                    self.refuse(getattr(error, "request_id", None), error.fields["message"])
                    continue
                if op == "heartbeat":
                    continue
                if op == "cancel":
                    with self.state:
                        current = self.current
                    if current is not None and current[0] == args.get("id"):
                        current[1].cancel()
                    continue
                if op == "hello":
                    self.refuse(request_id, "this session has already said hello")
                    continue
                self.requests.put((request_id, op, args))
        except OSError as error:
            self.end("the connection failed: %s" % error)
        finally:
            self.requests.put(None)

    def watch(self, lease):
        while self.ended is None:
            time.sleep(0.005)
            silent = time.monotonic() - self.heard
            if silent > lease:
                self.end("the heartbeat lapsed: nothing heard for %d ms (lease %d ms); the motion was stopped" % (silent * 1000, lease * 1000))
                try:
                    self.backend.stop()
                except Exception:
                    pass
                try:
                    self.sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                return

    def execute(self, op, args, token):
        args = validate(op, args)
        if op == "extremes":
            return self.backend.extremes()
        if op == "truth":
            if not self.server.options.truth:
                raise CellError.not_supported("ground truth (a server started with --truth)")
            return self.backend.truth(args["of"], args["name"])
        self.safety.check(op, args)
        b = self.backend
        if op == "prepare":
            result = b.prepare(args["parts"])
            self.safety.prepared = True
            return result
        if op == "observe":
            return b.observe(args["camera"], args["part"], args["hint"])
        if op == "calibration_stations":
            return b.calibration_stations(args["camera"], args["n"])
        if op == "move_to":
            return b.move_to(args["base_from_tool"], args["speed_m_s"], token)
        if op == "guarded_move":
            return b.guarded_move(args["motion"], token)
        if op == "follow_compliant":
            return b.follow_compliant(args["path"], args["stop"], token)
        if op == "tool_pose":
            return b.tool_pose()
        if op == "open_gripper":
            return b.open_gripper(args["width_m"])
        if op == "close_gripper":
            return b.close_gripper(args["speed_m_s"], args["force_n"])
        if op == "deploy_probe":
            return b.deploy_probe(args["deployed"])
        raise CellError.protocol("`%s` is not a request to the cell" % op)


class Server:
    """Serves one backend, one session at a time."""

    def __init__(self, backend, listen="127.0.0.1:7070", options=None, log=None):
        host, _, port = listen.rpartition(":")
        self.backend = backend
        self.options = options or ServeOptions()
        self.log = log or (lambda message: print(message, file=sys.stderr, flush=True))
        self.sock = socket.socket(socket.AF_INET6 if ":" in host.strip("[]") else socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host.strip("[]"), int(port)))
        self.sock.listen(8)
        self.busy = threading.Lock()
        self.sessions = 0
        self.closed = False

    @property
    def address(self):
        host, port = self.sock.getsockname()[:2]
        return "%s:%d" % (host, port)

    def serve_forever(self):
        while not self.closed:
            try:
                conn, peer = self.sock.accept()
            except OSError:
                return
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if not self.busy.acquire(blocking=False):
                try:
                    conn.sendall(protocol.reply_line(None, error=CellError.protocol(
                        "%s another session is active on this cell (one session at a time)" % protocol.BUSY)))
                    conn.close()
                except OSError:
                    pass
                self.log("refused a connection from %s:%d: another session is active" % peer[:2])
                continue
            self.sessions += 1
            threading.Thread(target=self._session, args=(conn, peer, self.sessions), daemon=True).start()

    def _session(self, conn, peer, number):
        try:
            reason = Session(self, conn, number, self.backend).run()
            self.log("session %d (%s:%d) ended: %s" % ((number,) + tuple(peer[:2]) + (reason,)))
        finally:
            # Free for the next session before the client sees the close.
            self.busy.release()
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            conn.close()

    def start(self):
        thread = threading.Thread(target=self.serve_forever, daemon=True)
        thread.start()
        return thread

    def close(self):
        self.closed = True
        try:
            self.sock.close()
        except OSError:
            pass


def read_token(path):
    with open(path) as f:
        token = f.read().strip()
    if not token:
        raise ValueError("the token file %s is empty" % path)
    return token


def main(backend_factory, argv=None, description=""):
    """The command line every backend shares: --listen, --token-file, --truth."""
    import argparse
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--listen", default="127.0.0.1:7070")
    parser.add_argument("--token-file")
    parser.add_argument("--truth", action="store_true", help="answer ground-truth requests")
    parser.add_argument("--seed", type=int, default=None)
    args = parser.parse_args(argv)
    token = read_token(args.token_file) if args.token_file else ""
    host = args.listen.rpartition(":")[0].strip("[]")
    if not token and host not in ("127.0.0.1", "::1", "localhost"):
        print("error: --listen %s is beyond loopback: give a --token-file" % args.listen, file=sys.stderr)
        return 2
    server = Server(backend_factory(args), args.listen, ServeOptions(token=token, truth=args.truth))
    print("listening on %s" % server.address, flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        server.backend.stop()
    return 0
