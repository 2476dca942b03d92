#!/usr/bin/env python3
"""Send every malformed request of docs/WIRE.md ("Which request gets which
status") to a running lhgd-daemon and print one JSON line per case with the
status it answered.

Written from docs/WIRE.md alone, with the wire structs of hang_mug.py; the
test `tests/tests/python_client.rs` runs it against a daemon on
`configs/small.toml` (max_points 2048, max_k 8) and compares each status with
the document.

    python3 examples/python/wire_errors.py --service lhgd/goal_pose
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import hang_mug as w  # noqa: E402  (the wire structs and the connection)

MUG = "mug_train_000"
AT = [0.3, -0.1, 0.1]


def base(h, request_id: int) -> None:
    """A valid request: a known mug at a known pose, the higher hook, K = 4."""
    h.flags = w.FLAG_MUG_POSE_KNOWN | w.FLAG_KNOWN_MUG
    h.k = 4
    h.request_id = request_id
    h.seed = request_id & 0xFFFF
    h.deadline_unix_ns = time.time_ns() + 20 * 10**9
    h.rack_pose[:] = [0.6, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    h.mug_pose[:] = [*AT, 1.0, 0.0, 0.0, 0.0]
    h.rack_len = w.put_bytes(h.rack, "rack_height")
    h.mug_len = w.put_bytes(h.mug, MUG)
    h.instruction_len = w.put_bytes(h.instruction, "place the mug on the higher rack")


def set_instruction(h, text: str) -> None:
    for i in range(w.MAX_INSTRUCTION_BYTES):
        h.instruction[i] = 0
    h.instruction_len = w.put_bytes(h.instruction, text)


def set_id(field, text: str) -> int:
    for i in range(w.MAX_ID_BYTES):
        field[i] = 0
    return w.put_bytes(field, text)


def case(name: str, h, cloud: np.ndarray) -> np.ndarray:
    """Break the valid request `h`/`cloud` the way the case names; returns the cloud to send."""
    if name == "WrongVersion":
        h.version = w.WIRE_VERSION + 7
    elif name == "UnknownFlags":
        h.flags |= 1 << 9
    elif name == "TooFewPoints":
        cloud = cloud[:10]
    elif name == "TooManyPoints":
        cloud = np.repeat(cloud[:1], 3000, axis=0)
    elif name == "NanInCloud":
        cloud[len(cloud) // 2, 1] = np.nan
    elif name == "InfiniteRackPose":
        h.rack_pose[1] = float("inf")
    elif name == "NotUnitQuaternion":
        h.mug_pose[:] = [0.0, 0.0, 0.0, 0.3, 0.3, 0.0, 0.0]
    elif name == "HugeCloudPoint":
        cloud[len(cloud) // 3, 0] = 1e20
    elif name == "HugeMugPose":
        h.mug_pose[2] = -1e20
    elif name == "HugeRackPose":
        h.rack_pose[0] = 3e38
    elif name == "WideCloud":
        cloud[0, 1] += 2.0
    elif name == "EmptyRackId":
        h.rack_len = 0
    elif name == "EmptyMugId":
        h.mug_len = 0
    elif name == "InstructionLengthOverflow":
        h.instruction_len = 9999
    elif name == "NotUtf8Instruction":
        h.instruction[0] = 0xFF
    elif name == "EmbeddingWrongSize":
        h.flags |= w.FLAG_EMBEDDING
        h.embedding_len = 10
        h.embedding[:10] = [0.1] * 10
    elif name == "ExtremeEmbedding":
        h.flags |= w.FLAG_EMBEDDING
        h.embedding_len = w.EMBEDDING_DIM
        h.embedding[:] = [1e38] * w.EMBEDDING_DIM
    elif name == "KTooLarge":
        h.k = 60
    elif name == "StepsNotConfigured":
        h.steps = 999
    elif name == "UnknownListener":
        h.listener_id[0], h.listener_id[1] = 0xBAD1D, 0
    elif name == "PastDeadline":
        h.deadline_unix_ns = 1
    elif name == "UnknownRack":
        h.rack_len = set_id(h.rack, "rack_red")
    elif name == "UnknownMug":
        h.mug_len = set_id(h.mug, "mug_nobody")
    elif name == "Ungrounded":
        set_instruction(h, "place the mug on the red rack")
    elif name == "HookNotOnRack":
        set_instruction(h, "place the mug on the longer rack")
    elif name == "NoPoseNoHandle":
        h.flags &= ~w.FLAG_MUG_POSE_KNOWN
        i = np.arange(len(cloud), dtype=np.float32)
        a = i * 0.37
        cloud = np.stack([0.3 + 0.04 * np.cos(a), 0.04 * np.sin(a), 0.1 + (i % 50) * 2e-3], axis=1)
    else:
        sys.exit(f"unknown case {name}")
    return np.ascontiguousarray(cloud, np.float32)


CASES = [
    "WrongVersion", "UnknownFlags", "TooFewPoints", "TooManyPoints", "NanInCloud",
    "InfiniteRackPose", "NotUnitQuaternion", "HugeCloudPoint", "HugeMugPose", "HugeRackPose",
    "WideCloud", "EmptyRackId", "EmptyMugId", "InstructionLengthOverflow", "NotUtf8Instruction",
    "EmbeddingWrongSize", "ExtremeEmbedding", "KTooLarge", "StepsNotConfigured",
    "UnknownListener", "PastDeadline", "UnknownRack", "UnknownMug", "Ungrounded",
    "HookNotOnRack", "NoPoseNoHandle",
]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--service", default="lhgd/goal_pose")
    p.add_argument("--points", type=int, default=512)
    p.add_argument("--timeout", type=float, default=20.0, help="seconds per case")
    p.add_argument("--cases", default=",".join(CASES), help="comma-separated subset")
    args = p.parse_args()
    conn = w.Connection(args.service, 4096)
    valid = w.mug_cloud(MUG, args.points, 0.0, AT, seed=3)
    for i, name in enumerate(args.cases.split(",")):
        request_id = (os.getpid() << 32) | (1000 + i)
        # The cloud depends on the case: build it on a scratch header first.
        scratch = w.RequestHeader()
        base(scratch, request_id)
        cloud = case(name, scratch, valid.copy())

        def fill(h, name=name, request_id=request_id):
            base(h, request_id)
            case(name, h, valid.copy())

        r, rtt_ms = conn.exchange(cloud, fill, args.timeout)
        if r is None:
            print(json.dumps({"case": name, "status": None, "message": f"no answer in {args.timeout} s"}))
            continue
        print(json.dumps({"case": name, "status": w.status_name(r), "message": w.message(r),
                          "rtt_ms": round(rtt_ms, 2)}), flush=True)


if __name__ == "__main__":
    main()
