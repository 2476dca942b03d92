#!/usr/bin/env python3
"""Ask lhgd-daemon where to hang a mug, from Python, over iceoryx2 shared memory.

Mirrors the wire layout of docs/WIRE.md with ctypes (wire version 1) and uses
the official iceoryx2 Python bindings (PyPI `iceoryx2` 0.10). See README.md
beside this file.

    python3 examples/python/hang_mug.py --service lhgd/goal_pose --cycles 3
"""

import argparse
import ctypes
import os
import pathlib
import sys
import time

import numpy as np
import iceoryx2 as iox2

WIRE_VERSION = 1
MAX_ID_BYTES = 32
MAX_INSTRUCTION_BYTES = 256
EMBEDDING_DIM = 384
MESSAGE_BYTES = 160
HOOK_LABEL_BYTES = 16
MAX_K = 64
ANY_HOOK = 255
FLAG_MUG_POSE_KNOWN = 1 << 0
FLAG_KNOWN_MUG = 1 << 1
FLAG_SKIP_GDC = 1 << 2
FLAG_EMBEDDING = 1 << 3
ANSWER_HANDLE_NOT_SEEN = 1 << 0  # WireTimings.answer_flags

STATUS = [
    "Ok", "VersionMismatch", "TooLarge", "TooFewPoints", "NonFinite", "NotUnitQuaternion",
    "UnknownRack", "UnknownMug", "UngroundedInstruction", "HookNotOnRack", "BadEmbedding",
    "BadParameter", "DeadlineExceeded", "Busy", "ShuttingDown", "Internal",
    "OutOfWorkspace", "PoseNotEstimable", "Unplannable", "DaemonUnavailable",
]
RETRY = {"Busy", "DeadlineExceeded", "ShuttingDown", "DaemonUnavailable"}  # docs/WIRE.md "retry?" column


class Point(ctypes.c_float * 3):
    """Rust `[f32; 3]`."""

    @staticmethod
    def type_name() -> str:
        return "[f32; 3]"


class RequestHeader(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_uint16),
        ("flags", ctypes.c_uint16),
        ("k", ctypes.c_uint16),
        ("steps", ctypes.c_uint16),
        ("instruction_len", ctypes.c_uint16),
        ("embedding_len", ctypes.c_uint16),
        ("rack_len", ctypes.c_uint8),
        ("mug_len", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8 * 2),
        ("request_id", ctypes.c_uint64),
        ("seed", ctypes.c_uint64),
        ("deadline_unix_ns", ctypes.c_uint64),
        ("listener_id", ctypes.c_uint64 * 2),
        ("rack_pose", ctypes.c_float * 7),
        ("mug_pose", ctypes.c_float * 7),
        ("rack", ctypes.c_uint8 * MAX_ID_BYTES),
        ("mug", ctypes.c_uint8 * MAX_ID_BYTES),
        ("instruction", ctypes.c_uint8 * MAX_INSTRUCTION_BYTES),
        ("embedding", ctypes.c_float * EMBEDDING_DIM),
    ]

    @staticmethod
    def type_name() -> str:
        return "lhgd::RequestHeader"


class WireCandidate(ctypes.Structure):
    _fields_ = [
        ("goal", ctypes.c_float * 7),
        ("delta", ctypes.c_float * 7),
        ("c_gdc", ctypes.c_float),
        ("iterations", ctypes.c_uint16),
        ("overlap", ctypes.c_uint8),
        ("hook", ctypes.c_uint8),
    ]


class WireTimings(ctypes.Structure):
    _fields_ = [(name, ctypes.c_uint32) for name in (
        "queue_us", "validate_us", "encode_us", "diffusion_us", "gdc_us", "total_us",
        "batch_size", "answer_flags")]


class GoalResponse(ctypes.Structure):
    _fields_ = [
        ("version", ctypes.c_uint16),
        ("status", ctypes.c_uint16),
        ("count", ctypes.c_uint16),
        ("hook", ctypes.c_uint8),
        ("message_len", ctypes.c_uint8),
        ("request_id", ctypes.c_uint64),
        ("timings", WireTimings),
        ("message", ctypes.c_uint8 * MESSAGE_BYTES),
        ("hook_label", ctypes.c_uint8 * HOOK_LABEL_BYTES),
        ("candidates", WireCandidate * MAX_K),
    ]

    @staticmethod
    def type_name() -> str:
        return "lhgd::GoalResponse"


# The layout docs/WIRE.md promises (and the Rust side asserts at compile time).
assert ctypes.sizeof(RequestHeader) == 1968 and RequestHeader.embedding.offset == 432
assert ctypes.sizeof(WireCandidate) == 64
assert ctypes.sizeof(GoalResponse) == 224 + 64 * 64 and GoalResponse.candidates.offset == 224


def put_bytes(field, text: str) -> int:
    data = text.encode()
    if len(data) > len(field):
        sys.exit(f"`{text}` is longer than {len(field)} bytes")
    ctypes.memmove(field, data, len(data))
    return len(data)


def mug_cloud(mug_id: str, n: int, yaw: float, at, seed: int) -> np.ndarray:
    """Area-weighted samples of the shipped mug's OBJ surface, placed in the world."""
    path = pathlib.Path(__file__).resolve().parents[2] / "assets" / "mugs" / f"{mug_id}.obj"
    verts, faces = [], []
    for line in path.read_text().splitlines():
        parts = line.split()
        if parts and parts[0] == "v":
            verts.append([float(x) for x in parts[1:4]])
        elif parts and parts[0] == "f":
            idx = [int(p.split("/")[0]) - 1 for p in parts[1:]]
            faces += [[idx[0], idx[i], idx[i + 1]] for i in range(1, len(idx) - 1)]
    v, f = np.asarray(verts, np.float32), np.asarray(faces)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    rng = np.random.default_rng(seed)
    tri = rng.choice(len(f), size=n, p=area / area.sum())
    u, w = rng.random((n, 1)), rng.random((n, 1))
    flip = (u + w) > 1
    u, w = np.where(flip, 1 - u, u), np.where(flip, 1 - w, w)
    local = a[tri] + u * (b[tri] - a[tri]) + w * (c[tri] - a[tri])
    cz, sz = np.cos(yaw), np.sin(yaw)
    rot = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]], np.float32)
    return (local @ rot.T + np.asarray(at, np.float32)).astype(np.float32)


class Connection:
    """The three services of docs/WIRE.md, opened (never created) as a client."""

    def __init__(self, service: str, max_points: int):
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        self.node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
        try:
            requests = (
                self.node.service_builder(iox2.ServiceName.new(service))
                .request_response(iox2.Slice[Point], GoalResponse)
                .request_header(RequestHeader)
                .open()
            )
            self.wake_daemon = (self.node.service_builder(iox2.ServiceName.new(service + "/wake_daemon"))
                                .event().open().notifier_builder().create())
            self.answers = (self.node.service_builder(iox2.ServiceName.new(service + "/wake_clients"))
                            .event().open().listener_builder().create())
        except iox2.RequestResponseOpenError as e:
            sys.exit(f"no lhgd-daemon serves `{service}` ({e}): start it with "
                     "`lhgd-daemon --config configs/rack.toml`")
        # A port's default slice length is 1: size it for the largest cloud.
        self.client = (requests.client_builder().initial_max_slice_len(max_points)
                       .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo).create())
        self.listener_id = self.answers.id.value

    def exchange(self, cloud: np.ndarray, fill, timeout: float):
        """Loan, let `fill(header)` write the header, copy the cloud, send,
        wake the daemon, wait for the answer with our request id."""
        n = len(cloud)
        request = self.client.loan_slice_uninit(n)
        h = request.user_header().contents
        ctypes.memset(ctypes.addressof(h), 0, ctypes.sizeof(h))
        h.version = WIRE_VERSION
        h.listener_id[0] = self.listener_id & (2**64 - 1)
        h.listener_id[1] = self.listener_id >> 64
        fill(h)
        h_id = h.request_id
        if n:
            # Write the cloud straight into the shared-memory payload (no per-float calls).
            view = np.ctypeslib.as_array((ctypes.c_float * (3 * n)).from_address(request.payload_ptr))
            view[:] = np.asarray(cloud, np.float32).reshape(-1)
        start = time.perf_counter()
        pending = request.assume_init().send()
        self.wake_daemon.notify()
        response = None
        while response is None:
            left = timeout - (time.perf_counter() - start)
            if left <= 0:
                pending.delete()
                return None, (time.perf_counter() - start) * 1e3
            # Wake-ups can be another client's: receive, and wait again if nothing came.
            self.answers.timed_wait(iox2.Duration.from_secs_f64(min(left, 0.1)))
            response = pending.receive()
            if response is not None and GoalResponse.from_buffer_copy(
                    response.payload().contents).request_id != h_id:
                response.delete()  # a stale answer for a dead client's slot
                response = None
        rtt_ms = (time.perf_counter() - start) * 1e3
        r = GoalResponse.from_buffer_copy(response.payload().contents)
        response.delete()
        pending.delete()
        return r, rtt_ms


def status_name(r: GoalResponse) -> str:
    return STATUS[r.status] if r.status < len(STATUS) else f"code {r.status}"


def message(r: GoalResponse) -> str:
    return bytes(r.message[:r.message_len]).decode(errors="replace")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--service", default="lhgd/goal_pose")
    p.add_argument("--rack", default="rack_height")
    p.add_argument("--mug", default="mug_unseen_000")
    p.add_argument("--instruction", default="place the mug on the higher rack")
    p.add_argument("--cycles", type=int, default=3)
    p.add_argument("--points", type=int, default=1024)
    p.add_argument("--k", type=int, default=8)
    p.add_argument("--timeout", type=float, default=5.0, help="seconds")
    args = p.parse_args()
    conn = Connection(args.service, args.points)

    for cycle in range(args.cycles):
        yaw, at = 0.3 * cycle, [0.30 + 0.01 * cycle, -0.15, 0.0]
        cloud = mug_cloud(args.mug, args.points, yaw, at, seed=cycle + 1)

        def fill(h):
            h.flags = FLAG_MUG_POSE_KNOWN | FLAG_KNOWN_MUG
            h.k = args.k
            h.request_id = (os.getpid() << 32) | cycle
            h.seed = cycle
            h.deadline_unix_ns = time.time_ns() + int(args.timeout * 1e9)
            h.rack_pose[:] = [0.55, 0.05, 0.0, 1.0, 0.0, 0.0, 0.0]
            h.mug_pose[:] = [*at, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
            h.rack_len = put_bytes(h.rack, args.rack)
            h.mug_len = put_bytes(h.mug, args.mug)
            h.instruction_len = put_bytes(h.instruction, args.instruction)

        r, rtt_ms = conn.exchange(cloud, fill, args.timeout)
        if r is None:
            sys.exit(f"cycle {cycle}: no answer within {args.timeout} s")
        status = status_name(r)
        if status != "Ok":
            retry = "retry later" if status in RETRY else "do not retry"
            sys.exit(f"cycle {cycle}: {status} ({retry}): {message(r)}")
        label = bytes(r.hook_label).rstrip(b"\0").decode() or "any"
        t = r.timings
        print(f"cycle {cycle}: {r.count} candidates, hook {label}, round trip {rtt_ms:.1f} ms "
              f"(diffusion {t.diffusion_us} µs, GDC {t.gdc_us} µs, batch of {t.batch_size})")
        if t.answer_flags & ANSWER_HANDLE_NOT_SEEN:
            print("  the cloud shows no handle: the goals may miss it; send a view that shows the handle")
        for rank in range(min(3, r.count)):
            c = r.candidates[rank]
            g = list(c.goal)
            print(f"  #{rank}: goal xyz [{g[0]:.3f}, {g[1]:.3f}, {g[2]:.3f}] m, "
                  f"q [{g[3]:.3f}, {g[4]:.3f}, {g[5]:.3f}, {g[6]:.3f}], C_GDC {c.c_gdc:.3f}, "
                  f"{'OVERLAPS' if c.overlap else 'collision-free'}")


if __name__ == "__main__":
    main()
