#!/usr/bin/env python3
"""Write examples/meshes/my_mug.stl: a mug mesh as people's files are, for the
README's "Your own mug" walk-through of `lhgd mug import`.

The mug is a procedural one of another seed than the shipped assets (so it is
in no split: neither trained on nor evaluated), written the awkward way: in
millimetres, y-up, its handle turned 130 degrees away from +x, moved off the
origin, its rim faces removed (an open rim), as a binary STL.

    lhgd assets --seed 7 --train-mugs 0 --unseen-mugs 1 --out-of-family-mugs 0 --out /tmp/seed7
    python3 tools/make_example_mesh.py /tmp/seed7/mugs/mug_unseen_000.obj examples/meshes/my_mug.stl
"""

import math
import struct
import sys


def main(src: str, dst: str) -> None:
    vertices, faces = [], []
    for line in open(src):
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            vertices.append(tuple(float(x) for x in parts[1:4]))
        elif parts[0] == "f":
            faces.append(tuple(int(p.split("/")[0]) - 1 for p in parts[1:4]))
    top = max(v[2] for v in vertices)
    faces = [f for f in faces if not all(abs(vertices[i][2] - top) < 1e-9 for i in f)]
    yaw = math.radians(130.0)
    c, s = math.cos(yaw), math.sin(yaw)

    def awkward(v):
        x, y, z = v
        x, y = c * x - s * y, s * x + c * y  # handle turned about the body axis
        x, y, z = x + 0.04, y - 0.02, z + 0.01  # moved off the origin
        return (1000.0 * x, 1000.0 * z, -1000.0 * y)  # millimetres, y-up

    out = [awkward(v) for v in vertices]
    with open(dst, "wb") as f:
        f.write(b"lhgd example mug: mm, y-up, open rim".ljust(80, b" "))
        f.write(struct.pack("<I", len(faces)))
        for a, b, cc in faces:
            f.write(struct.pack("<3f", 0.0, 0.0, 0.0))
            for i in (a, b, cc):
                f.write(struct.pack("<3f", *out[i]))
            f.write(struct.pack("<H", 0))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
