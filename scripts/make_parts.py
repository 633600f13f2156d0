#!/usr/bin/env python3
"""Writes the example STL parts of tasks/parts/ and the checker's broken
meshes of tests/data/check/err/parts/, in millimetres.

    python3 scripts/make_parts.py            # write them
    python3 scripts/make_parts.py --check    # fail if a file differs

Every solid is an extruded polygon (z up, faces counter-clockwise seen from
outside), optionally with a round blind bore from its bottom face. A bore is
a polygon of many sides whose *inscribed* circle has the declared radius, so
that a pin is never given less clearance than declared.
"""

import math
import struct
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BORE_SIDES = 64


def cap(polygon, z, up, fan_from=0):
    """A flat face from a fan around one vertex (any vertex of a convex
    polygon, the reflex vertex of an L)."""
    n = len(polygon)
    order = [polygon[(fan_from + k) % n] for k in range(n)]
    tris = []
    for k in range(1, n - 1):
        a, b, c = order[0], order[k], order[k + 1]
        tri = [(a[0], a[1], z), (b[0], b[1], z), (c[0], c[1], z)]
        tris.append(tri if up else [tri[0], tri[2], tri[1]])
    return tris


def walls(polygon, z0, z1, inward=False):
    """The side faces of a counter-clockwise polygon from z0 to z1, facing
    out of it (or into it, for a bore)."""
    tris = []
    n = len(polygon)
    for k in range(n):
        a, b = polygon[k], polygon[(k + 1) % n]
        a0, b0 = (a[0], a[1], z0), (b[0], b[1], z0)
        a1, b1 = (a[0], a[1], z1), (b[0], b[1], z1)
        if inward:
            tris += [[a0, b1, b0], [a0, a1, b1]]
        else:
            tris += [[a0, b0, b1], [a0, b1, a1]]
    return tris


def circle(cx, cy, radius, sides=BORE_SIDES):
    """A polygon whose inscribed circle has `radius`."""
    r = radius / math.cos(math.pi / sides)
    return [
        (cx + r * math.cos(2 * math.pi * k / sides), cy + r * math.sin(2 * math.pi * k / sides))
        for k in range(sides)
    ]


def annulus_down(outer, inner, centre, z):
    """The face between a convex outer polygon and an inner one around
    `centre`, facing −z: the two rings zipped by their angle."""
    def angles(ring):
        a = [math.atan2(p[1] - centre[1], p[0] - centre[0]) % (2 * math.pi) for p in ring]
        start = min(range(len(ring)), key=lambda k: a[k])
        ring = ring[start:] + ring[:start]
        a = a[start:] + a[:start]
        for k in range(1, len(a)):
            while a[k] < a[k - 1]:
                a[k] += 2 * math.pi
        return ring, a

    o, ao = angles(outer)
    i, ai = angles(inner)
    n, m = len(o), len(i)
    at = lambda ring, a, k: (ring[k % len(ring)], a[k] if k < len(a) else a[0] + 2 * math.pi)
    p3 = lambda p: (p[0], p[1], z)
    tris = []
    k = j = 0
    while k < n or j < m:
        if j == m or (k < n and at(o, ao, k + 1)[1] <= at(i, ai, j + 1)[1]):
            tris.append([p3(o[k % n]), p3(i[j % m]), p3(o[(k + 1) % n])])
            k += 1
        else:
            tris.append([p3(o[k % n]), p3(i[j % m]), p3(i[(j + 1) % m])])
            j += 1
    return tris


def prism(outer, z0, z1, bore=None, fan_from=0):
    """An extruded polygon; `bore` = (x, y, radius, depth) from the bottom."""
    tris = cap(outer, z1, True, fan_from) + walls(outer, z0, z1)
    if bore is None:
        return tris + cap(outer, z0, False, fan_from)
    x, y, radius, depth = bore
    ring = circle(x, y, radius)
    top = z0 + depth
    tris += annulus_down(outer, ring, (x, y), z0)
    tris += walls(ring, z0, top, inward=True)
    n = len(ring)
    tris += [[(x, y, top), (ring[(k + 1) % n][0], ring[(k + 1) % n][1], top),
              (ring[k][0], ring[k][1], top)] for k in range(n)]
    return tris


def rotate_x90(tris):
    """About x by +90°: (x, y, z) → (x, −z, y); a rotation keeps the faces'
    orientation."""
    return [[(p[0], -p[2], p[1]) for p in t] for t in tris]


def binary(tris):
    out = bytearray(80)
    out += struct.pack("<I", len(tris))
    for t in tris:
        a, b, c = t
        u = [b[k] - a[k] for k in range(3)]
        v = [c[k] - a[k] for k in range(3)]
        n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
        norm = math.sqrt(sum(x * x for x in n)) or 1.0
        out += struct.pack("<3f", *(x / norm for x in n))
        for p in t:
            out += struct.pack("<3f", *p)
        out += b"\0\0"
    return bytes(out)


def ascii(tris, name):
    lines = [f"solid {name}"]
    for t in tris:
        lines += ["  facet normal 0 0 0", "    outer loop"]
        lines += [f"      vertex {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}" for p in t]
        lines += ["    endloop", "  endfacet"]
    lines.append(f"endsolid {name}")
    return ("\n".join(lines) + "\n").encode()


def hexagon(across_flats):
    r = across_flats / 2 / math.cos(math.pi / 6)
    return [(r * math.cos(math.pi / 3 * k), r * math.sin(math.pi / 3 * k)) for k in range(6)]


def rectangle(x, y):
    return [(-x / 2, -y / 2), (x / 2, -y / 2), (x / 2, y / 2), (-x / 2, y / 2)]


def solids():
    """The example solids, by name (mm)."""
    l_shape = [(-30, 0), (30, 0), (30, 8), (-22, 8), (-22, 50), (-30, 50)]
    return {
        "hex_bore": prism(hexagon(40), -30, 30, bore=(0, 0, 2.25, 20)),
        "box_bore": prism(rectangle(20, 50), -55, 55, bore=(0, 0, 4.5, 30)),
        "bracket": rotate_x90(prism(l_shape, -20, 20, fan_from=3)),
        "box": prism(rectangle(20, 50), -55, 55),
    }


def parts():
    """Every file this script writes, by its path from the repository."""
    solid = solids()
    plain = solid["box"]
    return {
        # 40 mm across flats, 60 mm tall, a 4.5 mm bore 20 mm deep from the
        # bottom: the hexagonal part; its frame at its centre.
        "tasks/parts/hex_bore.stl": binary(solid["hex_bore"]),
        # tasks/single_pin.task's obj2 as a mesh (ASCII, to read both forms).
        "tasks/parts/box_bore.stl": ascii(solid["box_bore"], "box_bore"),
        # An L-bracket, its frame at the bottom of its base leg (not its
        # centre): a pin stands on the base leg's top face at z = 8 mm.
        "tasks/parts/bracket.stl": binary(solid["bracket"]),
        # The checker's broken meshes.
        "tests/data/check/err/parts/open.stl": binary(plain[:-1]),
        "tests/data/check/err/parts/flipped.stl": binary(
            [plain[0][::-1]] + plain[1:]),
        "tests/data/check/err/parts/plain_box.stl": binary(plain),
        # Seeds of the STL fuzz target (tests/fuzz.rs).
        "tests/data/fuzz/corpus/stl/box.stl": ascii(plain, "box"),
        "tests/data/fuzz/corpus/stl/hex_bore.stl": ascii(solid["hex_bore"], "hex_bore"),
    }


def main():
    check = "--check" in sys.argv[1:]
    stale = []
    for relative, data in parts().items():
        path = ROOT / relative
        if check:
            if not path.exists() or path.read_bytes() != data:
                stale.append(relative)
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        print(f"wrote {relative} ({len(data)} bytes)")
    if stale:
        print("out of date (run python3 scripts/make_parts.py):", *stale, sep="\n  ")
        sys.exit(1)


if __name__ == "__main__":
    main()
