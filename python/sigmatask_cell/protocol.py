"""The cell protocol, version 1: messages, poses, point clouds and errors.

Newline-delimited JSON over TCP. A request is ``{"id": N, "op": ..., "args":
{...}}``; its reply is ``{"id": N, "ok": ..., "now_s": T}`` or ``{"id": N,
"error": {"kind": ...}, "now_s": T}``. ``heartbeat`` and ``cancel`` carry no
id and are not answered. Every key names its unit; a pose is ``{"xyz_m": [x,
y, z], "quat_wxyz": [w, x, y, z]}``.
"""

import base64
import hmac
import json
import math
import struct

VERSION = 1
MAX_REQUEST_BYTES = 1 << 20
MAX_HELLO_BYTES = 4096
BUSY = "busy:"
POINTS_ENCODING = "f64le-xyz-base64"

OPS = (
    "hello", "heartbeat", "cancel", "prepare", "observe", "calibration_stations",
    "move_to", "guarded_move", "follow_compliant", "tool_pose", "open_gripper",
    "close_gripper", "deploy_probe", "extremes", "truth",
)


class CellError(Exception):
    """A cell error, one to one with sigmatask's ``CellError`` (its ``kind`` and fields)."""

    KINDS = {
        "cancelled": (),
        "timeout": ("after", "limit"),
        "force_limit": ("measured", "limit"),
        "speed_limit": ("commanded", "limit"),
        "workspace": ("xyz",),
        "not_supported": ("capability",),
        "device": ("message",),
        "protocol": ("message",),
        "link": ("message",),
    }

    def __init__(self, kind, **fields):
        if kind not in self.KINDS:
            raise ValueError("unknown cell error kind %r" % kind)
        missing = set(self.KINDS[kind]) - set(fields)
        if missing:
            raise ValueError("cell error %s needs %s" % (kind, sorted(missing)))
        super().__init__("%s %s" % (kind, fields))
        self.kind = kind
        self.fields = fields

    def to_json(self):
        out = {"kind": self.kind}
        out.update(self.fields)
        return out

    @classmethod
    def cancelled(cls):
        return cls("cancelled")

    @classmethod
    def device(cls, message):
        return cls("device", message=message)

    @classmethod
    def protocol(cls, message):
        return cls("protocol", message=message)

    @classmethod
    def not_supported(cls, capability):
        return cls("not_supported", capability=capability)


def same_token(expected, presented):
    """Constant-time comparison of the token (bytes or str)."""
    if isinstance(expected, str):
        expected = expected.encode()
    if isinstance(presented, str):
        presented = presented.encode()
    return hmac.compare_digest(expected, presented)


def reply_line(request_id, ok=None, error=None, now_s=0.0):
    """One reply line, newline included."""
    reply = {"id": request_id, "now_s": now_s}
    if error is not None:
        reply["error"] = error.to_json() if isinstance(error, CellError) else error
    else:
        reply["ok"] = ok
    return (json.dumps(reply, allow_nan=False, separators=(",", ":")) + "\n").encode()


def parse_request(line):
    """(id, op, args) of a request line; raises CellError(protocol) with a clear message."""
    try:
        message = json.loads(line)
    except (ValueError, UnicodeDecodeError) as error:
        raise CellError.protocol("not a JSON object: %s" % error)
    if not isinstance(message, dict):
        raise CellError.protocol("a request is a JSON object")
    request_id = message.get("id")
    if request_id is not None and (isinstance(request_id, bool) or not isinstance(request_id, int) or request_id < 0):
        raise CellError.protocol("`id` must be a whole number")
    op = message.get("op")
    if not isinstance(op, str):
        raise _with_id(CellError.protocol("a request needs an `op` string"), request_id)
    if op not in OPS:
        raise _with_id(CellError.protocol("unknown op `%s` (protocol %d has: %s)" % (op, VERSION, ", ".join(OPS))), request_id)
    args = message.get("args", {})
    if args is None:
        args = {}
    if not isinstance(args, dict):
        raise _with_id(CellError.protocol("`%s`: `args` must be an object" % op), request_id)
    if request_id is None and op not in ("heartbeat", "cancel"):
        raise CellError.protocol("`%s` needs an `id`" % op)
    return request_id, op, args


def _with_id(error, request_id):
    error.request_id = request_id
    return error


def finite(what, values):
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CellError.protocol("%s must be finite numbers" % what)
    return [float(v) for v in values]


def arg(args, key, op):
    if key not in args:
        raise CellError.protocol("`%s`: missing field `%s`" % (op, key))
    return args[key]


def number(args, key, op):
    return finite("`%s`.%s" % (op, key), [arg(args, key, op)])[0]


def vector(args, key, op, n=3):
    value = arg(args, key, op)
    if not isinstance(value, list) or len(value) != n:
        raise CellError.protocol("`%s`.%s must be %d numbers" % (op, key, n))
    return finite("`%s`.%s" % (op, key), value)


def pose_from(value, what="a pose"):
    """(xyz, quat_wxyz) of a wire pose, validated, the quaternion normalised."""
    if not isinstance(value, dict) or set(value) != {"xyz_m", "quat_wxyz"}:
        raise CellError.protocol("%s is {xyz_m, quat_wxyz}" % what)
    xyz = vector(value, "xyz_m", what)
    q = vector(value, "quat_wxyz", what, 4)
    norm = math.sqrt(sum(c * c for c in q))
    if norm < 1e-12:
        raise CellError.protocol("%s: the quaternion is zero" % what)
    if abs(norm - 1.0) > 1e-9:
        q = [c / norm for c in q]
    return xyz, q


def pose_to(xyz, quat_wxyz):
    return {"xyz_m": [float(c) for c in xyz], "quat_wxyz": [float(c) for c in quat_wxyz]}


def unit(values, what):
    norm = math.sqrt(sum(c * c for c in values))
    if norm < 1e-12:
        raise CellError.protocol("%s must not be zero" % what)
    return [c / norm for c in values]


def encode_points(points):
    """Points (x, y, z) as the compact wire encoding."""
    data = b"".join(struct.pack("<3d", *p) for p in points)
    return {"encoding": POINTS_ENCODING, "count": len(points), "data": base64.b64encode(data).decode()}


def decode_points(value):
    if value.get("encoding") != POINTS_ENCODING:
        raise CellError.protocol("points: unknown encoding")
    data = base64.b64decode(value["data"], validate=True)
    if len(data) != 24 * value["count"]:
        raise CellError.protocol("points: 24 bytes per point")
    return [struct.unpack_from("<3d", data, 24 * i) for i in range(value["count"])]


# Rotations, for backends that speak rotation vectors (UR) or need to move points.

def quat_multiply(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def quat_conjugate(q):
    return [q[0], -q[1], -q[2], -q[3]]


def quat_rotate(q, v):
    w = quat_multiply(quat_multiply(q, [0.0] + list(v)), quat_conjugate(q))
    return w[1:]


def quat_to_rotvec(q):
    w, x, y, z = q
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return [2 * x, 2 * y, 2 * z]
    angle = 2 * math.atan2(s, w)
    return [angle * x / s, angle * y / s, angle * z / s]


def rotvec_to_quat(r):
    angle = math.sqrt(sum(c * c for c in r))
    if angle < 1e-12:
        return [1.0, r[0] / 2, r[1] / 2, r[2] / 2]
    s = math.sin(angle / 2) / angle
    return [math.cos(angle / 2), r[0] * s, r[1] * s, r[2] * s]


def compose(a, b):
    """a ∘ b for poses (xyz, quat)."""
    (ta, qa), (tb, qb) = a, b
    rotated = quat_rotate(qa, tb)
    return [ta[i] + rotated[i] for i in range(3)], quat_multiply(qa, qb)


def inverse(a):
    t, q = a
    qi = quat_conjugate(q)
    ti = quat_rotate(qi, t)
    return [-c for c in ti], qi
