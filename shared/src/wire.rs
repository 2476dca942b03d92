//! The zero-copy wire types exchanged over iceoryx2 (layout in `docs/WIRE.md`).
//!
//! A request is a slice of `[f32; 3]` points (the observed mug cloud, world
//! frame, metres) with a fixed-size [`RequestHeader`] as its iceoryx2 user
//! header; the answer is one fixed-size [`GoalResponse`]. Every type is
//! `#[repr(C)]` with explicit padding and a pinned `type_name`, so a foreign
//! client (Python `ctypes`, C) can mirror it byte for byte. The offsets are
//! asserted at compile time below; change them only with [`WIRE_VERSION`].
//!
//! [`RequestHeader::decode`] is the one place every wire-level field is
//! checked (version, flags, lengths, UTF-8, finite numbers, unit quaternions,
//! limits). What needs the daemon's assets (rack ids, grounding) is checked
//! by the engine's pipeline.

use core::mem::{offset_of, size_of};

use iceoryx2::prelude::ZeroCopySend;

use crate::{PoseWire, Status, WIRE_VERSION, limits};

/// One point of the observed cloud: `[x, y, z]`, metres, world frame.
pub type Point = [f32; 3];

/// Width of the instruction embedding field (the shipped MiniLM encoder).
pub const EMBEDDING_DIM: usize = 384;
/// Longest status message in a response, bytes (UTF-8, cut at a char boundary).
pub const MESSAGE_BYTES: usize = 160;
/// Longest hook label in a response, bytes.
pub const HOOK_LABEL_BYTES: usize = 16;
/// `hook` value meaning "any hook" (the instruction did not pick one).
pub const ANY_HOOK: u8 = u8::MAX;

/// Request flag bits.
pub mod flags {
    /// `mug_pose` holds the mug's current world pose; else the daemon estimates it.
    pub const MUG_POSE_KNOWN: u16 = 1 << 0;
    /// `mug` names a known mug (its mesh serves the collision checks).
    pub const KNOWN_MUG: u16 = 1 << 1;
    /// Return the raw diffusion samples, scored but not corrected.
    pub const SKIP_GDC: u16 = 1 << 2;
    /// The instruction is `embedding[..embedding_len]`, not `instruction` text.
    pub const EMBEDDING: u16 = 1 << 3;
    /// Every bit this version defines; others are rejected.
    pub const ALL: u16 = MUG_POSE_KNOWN | KNOWN_MUG | SKIP_GDC | EMBEDDING;
}

/// Bits of an answer's [`WireTimings::answer_flags`] (all 0 in an error
/// response). A client that meets a bit it does not know ignores it.
pub mod answer_flags {
    /// The mug was unknown (no mesh) and its cloud shows no handle: the
    /// candidates' `overlap` flags cannot speak for the handle, and a goal
    /// may miss it. Send a view that shows the handle.
    pub const HANDLE_NOT_SEEN: u32 = 1 << 0;
}

/// iceoryx2 user header of a request; the payload is `[Point]`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("lhgd::RequestHeader")]
#[repr(C)]
pub struct RequestHeader {
    /// Must equal [`WIRE_VERSION`].
    pub version: u16,
    /// [`flags`] bits.
    pub flags: u16,
    /// Candidates wanted; 0 = the daemon's default.
    pub k: u16,
    /// Reverse-diffusion steps; 0 = the daemon's configured steps.
    pub steps: u16,
    /// Bytes used in `instruction`.
    pub instruction_len: u16,
    /// Values used in `embedding` (with [`flags::EMBEDDING`]).
    pub embedding_len: u16,
    /// Bytes used in `rack`.
    pub rack_len: u8,
    /// Bytes used in `mug` (with [`flags::KNOWN_MUG`]).
    pub mug_len: u8,
    pub reserved: [u8; 2],
    /// Chosen by the client, echoed in the response.
    pub request_id: u64,
    /// Sampler seed: the same seed gives the same goal poses.
    pub seed: u64,
    /// Absolute deadline, nanoseconds since the Unix epoch; 0 = none.
    pub deadline_unix_ns: u64,
    /// The client's wake-up listener id (u128 as `[lo, hi]`); 0 = poll.
    pub listener_id: [u64; 2],
    /// World pose of the rack frame.
    pub rack_pose: PoseWire,
    /// World pose of the mug frame now (with [`flags::MUG_POSE_KNOWN`]).
    pub mug_pose: PoseWire,
    pub rack: [u8; limits::MAX_ID_BYTES],
    pub mug: [u8; limits::MAX_ID_BYTES],
    pub instruction: [u8; limits::MAX_INSTRUCTION_BYTES],
    pub embedding: [f32; EMBEDDING_DIM],
}

/// The identity pose `[0, 0, 0, 1, 0, 0, 0]`.
pub const IDENTITY: PoseWire = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];

impl Default for RequestHeader {
    fn default() -> Self {
        RequestHeader {
            version: WIRE_VERSION,
            flags: 0,
            k: 0,
            steps: 0,
            instruction_len: 0,
            embedding_len: 0,
            rack_len: 0,
            mug_len: 0,
            reserved: [0; 2],
            request_id: 0,
            seed: 0,
            deadline_unix_ns: 0,
            listener_id: [0; 2],
            rack_pose: IDENTITY,
            mug_pose: IDENTITY,
            rack: [0; limits::MAX_ID_BYTES],
            mug: [0; limits::MAX_ID_BYTES],
            instruction: [0; limits::MAX_INSTRUCTION_BYTES],
            embedding: [0.0; EMBEDDING_DIM],
        }
    }
}

/// One ranked candidate of a response.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("lhgd::WireCandidate")]
#[repr(C)]
pub struct WireCandidate {
    /// Goal pose of the mug frame, world.
    pub goal: PoseWire,
    /// ΔT: moves the observed points to their goal positions.
    pub delta: PoseWire,
    /// C_GDC: largest fraction of the rack volume the mug covers when lowered
    /// (higher is better: the mug is caught by the hook; 0 = falls free).
    pub c_gdc: f32,
    /// GDC correction iterations spent.
    pub iterations: u16,
    /// 1 when the pose still overlaps the rack by more than the tolerance.
    pub overlap: u8,
    /// Index of the rack hook this pose hangs on.
    pub hook: u8,
}

impl WireCandidate {
    pub const EMPTY: WireCandidate = WireCandidate {
        goal: IDENTITY,
        delta: IDENTITY,
        c_gdc: 0.0,
        iterations: 0,
        overlap: 0,
        hook: 0,
    };
}

/// Per-stage timings in microseconds (u32: up to 71 minutes).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("lhgd::WireTimings")]
#[repr(C)]
pub struct WireTimings {
    /// From receipt by the daemon to the start of its batch.
    pub queue_us: u32,
    pub validate_us: u32,
    pub encode_us: u32,
    /// The batched reverse diffusion (shared by the batch).
    pub diffusion_us: u32,
    pub gdc_us: u32,
    /// Receipt to answer, inside the daemon.
    pub total_us: u32,
    /// Requests in the batch this one ran in.
    pub batch_size: u32,
    /// Not a timing: what the daemon knows about its answer ([`answer_flags`]).
    /// Version 1 daemons before it wrote 0 here (`reserved`).
    pub answer_flags: u32,
}

/// The answer to one request.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("lhgd::GoalResponse")]
#[repr(C)]
pub struct GoalResponse {
    pub version: u16,
    /// [`Status`] code.
    pub status: u16,
    /// Candidates used in `candidates`, ranked best first.
    pub count: u16,
    /// Grounded hook index on the rack, [`ANY_HOOK`] for "any".
    pub hook: u8,
    /// Bytes used in `message`.
    pub message_len: u8,
    /// The request's `request_id`.
    pub request_id: u64,
    pub timings: WireTimings,
    /// Why a request failed (empty on success).
    pub message: [u8; MESSAGE_BYTES],
    /// Label of the grounded hook ("higher", …), empty for "any".
    pub hook_label: [u8; HOOK_LABEL_BYTES],
    pub candidates: [WireCandidate; limits::MAX_K],
}

impl GoalResponse {
    /// An answer with no candidates.
    pub fn new(request_id: u64, status: Status, message: &str) -> GoalResponse {
        let mut r = GoalResponse {
            version: WIRE_VERSION,
            status: status.code(),
            count: 0,
            hook: ANY_HOOK,
            message_len: 0,
            request_id,
            timings: WireTimings::default(),
            message: [0; MESSAGE_BYTES],
            hook_label: [0; HOOK_LABEL_BYTES],
            candidates: [WireCandidate::EMPTY; limits::MAX_K],
        };
        r.message_len = copy_truncated(message, &mut r.message) as u8;
        r
    }

    pub fn set_hook_label(&mut self, label: &str) {
        self.hook_label = [0; HOOK_LABEL_BYTES];
        copy_truncated(label, &mut self.hook_label);
    }

    /// The status, `None` if the code is unknown to this version.
    pub fn status(&self) -> Option<Status> {
        Status::from_code(self.status)
    }

    pub fn message(&self) -> &str {
        str_field(&self.message, self.message_len as usize)
    }

    pub fn hook_label(&self) -> &str {
        let n = self
            .hook_label
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(HOOK_LABEL_BYTES);
        str_field(&self.hook_label, n)
    }

    /// The used candidates (`count` clamped to the array).
    pub fn candidates(&self) -> &[WireCandidate] {
        &self.candidates[..(self.count as usize).min(limits::MAX_K)]
    }
}

/// Copy as much of `s` as fits, cut at a char boundary; returns bytes copied.
fn copy_truncated(s: &str, dst: &mut [u8]) -> usize {
    let mut n = s.len().min(dst.len());
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    dst[..n].copy_from_slice(&s.as_bytes()[..n]);
    n
}

fn str_field(bytes: &[u8], len: usize) -> &str {
    let b = &bytes[..len.min(bytes.len())];
    // A peer could send invalid UTF-8; show the valid prefix rather than fail.
    match core::str::from_utf8(b) {
        Ok(s) => s,
        Err(e) => core::str::from_utf8(&b[..e.valid_up_to()]).unwrap_or(""),
    }
}

/// A wire-level defect: the status to answer and a message naming the field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WireError {
    pub status: Status,
    pub message: String,
}

impl core::fmt::Display for WireError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}: {}", self.status, self.message)
    }
}

impl std::error::Error for WireError {}

fn wire_err<T>(status: Status, message: String) -> Result<T, WireError> {
    Err(WireError { status, message })
}

/// How a decoded request states its instruction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WireInstruction<'a> {
    Text(&'a str),
    Embedding(&'a [f32]),
}

/// A request whose wire fields all passed; borrows the header and the cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodedRequest<'a> {
    pub request_id: u64,
    pub rack: &'a str,
    pub rack_pose: PoseWire,
    pub mug_pose: Option<PoseWire>,
    pub known_mug: Option<&'a str>,
    pub instruction: WireInstruction<'a>,
    /// `None` = the daemon's default.
    pub k: Option<usize>,
    /// `None` = the daemon's configured steps.
    pub steps: Option<usize>,
    pub seed: u64,
    pub skip_gdc: bool,
    /// `None` = no deadline.
    pub deadline_unix_ns: Option<u64>,
    pub cloud: &'a [Point],
}

fn id_field<'a>(what: &str, bytes: &'a [u8], len: usize) -> Result<&'a str, WireError> {
    if len == 0 {
        return wire_err(
            Status::BadParameter,
            format!("{what} id is empty ({what}_len = 0)"),
        );
    }
    if len > bytes.len() {
        return wire_err(
            Status::TooLarge,
            format!("{what} id length {len}, at most {}", bytes.len()),
        );
    }
    core::str::from_utf8(&bytes[..len])
        .map_err(|_| WireError {
            status: Status::BadParameter,
            message: format!("{what} id is not UTF-8"),
        })
        .and_then(|s| {
            if s.chars().all(|c| c.is_ascii_graphic()) {
                Ok(s)
            } else {
                wire_err(
                    Status::BadParameter,
                    format!("{what} id `{}` has non-printable bytes", s.escape_debug()),
                )
            }
        })
}

/// Checks the workspace bound of docs/WIRE.md: every coordinate of the
/// cloud and of the pose translations within ±[`limits::MAX_COORDINATE_M`],
/// the cloud inside a box of side [`limits::MAX_CLOUD_EXTENT_M`], and, with a
/// mug pose, every point within that distance of the mug frame's origin.
/// Inputs must be finite (checked first). With these bounds the model only
/// ever sees a mug-frame cloud of at most a metre, so its numbers stay
/// finite; without them one request's 1e20 m point overflowed the network.
pub fn check_workspace(
    cloud: impl IntoIterator<Item = [f32; 3]>,
    rack_pose: &PoseWire,
    mug_pose: Option<&PoseWire>,
) -> Result<(), WireError> {
    use limits::{MAX_CLOUD_EXTENT_M as EXTENT, MAX_COORDINATE_M as COORD};
    for (what, p) in [("rack_pose", Some(rack_pose)), ("mug_pose", mug_pose)] {
        if let Some(p) = p
            && let Some(i) = p[..3].iter().position(|v| v.abs() > COORD)
        {
            return wire_err(
                Status::OutOfWorkspace,
                format!("{what}[{i}] = {} m, the workspace bound is ±{COORD} m", p[i]),
            );
        }
    }
    let origin = mug_pose.map(|p| [p[0], p[1], p[2]]);
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for (i, p) in cloud.into_iter().enumerate() {
        if p.iter().any(|v| v.abs() > COORD) {
            return wire_err(
                Status::OutOfWorkspace,
                format!("cloud point {i} = {p:?} m, the workspace bound is ±{COORD} m"),
            );
        }
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
        if let Some(o) = origin {
            let d2: f32 = (0..3).map(|a| (p[a] - o[a]) * (p[a] - o[a])).sum();
            if d2 > EXTENT * EXTENT {
                return wire_err(
                    Status::OutOfWorkspace,
                    format!(
                        "cloud point {i} is {:.3} m from the mug pose, at most {EXTENT} m: is the pose in the cloud's frame and units?",
                        d2.sqrt()
                    ),
                );
            }
        }
    }
    if let Some(a) = (0..3).find(|&a| hi[a] - lo[a] > EXTENT) {
        return wire_err(
            Status::OutOfWorkspace,
            format!(
                "the cloud spans {:.3} m along {}, at most {EXTENT} m: send one mug's points, in metres",
                hi[a] - lo[a],
                ["x", "y", "z"][a]
            ),
        );
    }
    Ok(())
}

/// What one pass over a cloud learns, with no early exit so that it runs
/// in SIMD lanes: whether every coordinate is within ±[`limits::MAX_COORDINATE_M`]
/// (a NaN fails that comparison, so `within` also means finite), and the
/// per-axis bounds (meaningful only when `within`).
#[derive(Debug, Clone, Copy)]
struct CloudBounds {
    within: bool,
    lo: Point,
    hi: Point,
}

impl CloudBounds {
    /// Eight points (24 coordinates) per step: lane `j` holds axis `j % 3`,
    /// so the lanes fold to the three axes at the end. `if v < lo` (not
    /// `f32::min`) is a plain SIMD min; the order of a min does not change
    /// its value for non-NaN inputs, and a NaN clears `within`.
    fn of(cloud: &[Point]) -> CloudBounds {
        use limits::MAX_COORDINATE_M as COORD;
        const LANES: usize = 24;
        let flat = cloud.as_flattened();
        let mut lo = [f32::INFINITY; LANES];
        let mut hi = [f32::NEG_INFINITY; LANES];
        let mut within = [true; LANES];
        let mut take = |c: &[f32]| {
            for j in 0..LANES {
                let v = c[j];
                within[j] &= v.abs() <= COORD;
                lo[j] = if v < lo[j] { v } else { lo[j] };
                hi[j] = if v > hi[j] { v } else { hi[j] };
            }
        };
        let chunks = flat.chunks_exact(LANES);
        let tail = chunks.remainder();
        chunks.for_each(&mut take);
        if !tail.is_empty() {
            // The last points, padded with copies of the first point (its
            // coordinates in their lanes): a point already counted changes
            // neither the bounds nor `within`.
            let mut padded: [f32; LANES] = std::array::from_fn(|j| flat[j % 3]);
            padded[..tail.len()].copy_from_slice(tail);
            take(&padded);
        }
        let mut b = CloudBounds {
            within: within.iter().all(|&w| w),
            lo: [f32::INFINITY; 3],
            hi: [f32::NEG_INFINITY; 3],
        };
        for j in 0..LANES {
            let a = j % 3;
            b.lo[a] = if lo[j] < b.lo[a] { lo[j] } else { b.lo[a] };
            b.hi[a] = if hi[j] > b.hi[a] { hi[j] } else { b.hi[a] };
        }
        b
    }

    /// Whether [`check_workspace`] passes this cloud, decided from the
    /// bounds alone; `false` means "not sure", never "fails". Every point
    /// lies in the box, and rounding is monotone, so no point's distance to
    /// the mug origin (computed as `check_workspace` computes it) exceeds
    /// that of the box's farthest corner.
    fn surely_in_workspace(&self, rack_pose: &PoseWire, mug_pose: Option<&PoseWire>) -> bool {
        use limits::{MAX_CLOUD_EXTENT_M as EXTENT, MAX_COORDINATE_M as COORD};
        let pose_ok = |p: &PoseWire| p[..3].iter().all(|v| v.abs() <= COORD);
        if !self.within || !pose_ok(rack_pose) || !mug_pose.is_none_or(pose_ok) {
            return false;
        }
        if (0..3).any(|a| self.hi[a] - self.lo[a] > EXTENT) {
            return false;
        }
        mug_pose.is_none_or(|o| {
            let far = |a: usize| (self.lo[a] - o[a]).abs().max((self.hi[a] - o[a]).abs());
            let d2: f32 = (0..3).map(|a| far(a) * far(a)).sum();
            d2 <= EXTENT * EXTENT
        })
    }
}

/// [`check_workspace`] on a slice, with the same answer and message: one
/// lane pass ([`CloudBounds`]) settles the usual, valid request; only a
/// cloud it cannot clear is walked point by point for the message.
fn check_cloud_workspace(
    cloud: &[Point],
    bounds: &CloudBounds,
    rack_pose: &PoseWire,
    mug_pose: Option<&PoseWire>,
) -> Result<(), WireError> {
    if bounds.surely_in_workspace(rack_pose, mug_pose) {
        return Ok(());
    }
    check_workspace(cloud.iter().copied(), rack_pose, mug_pose)
}

/// Checks a pose on the wire: finite, unit quaternion (±[`limits::UNIT_QUATERNION_TOL`]).
pub fn check_pose(what: &str, p: &PoseWire) -> Result<(), WireError> {
    if let Some(i) = p.iter().position(|v| !v.is_finite()) {
        return wire_err(Status::NonFinite, format!("{what}[{i}] is {}", p[i]));
    }
    let norm = (p[3] * p[3] + p[4] * p[4] + p[5] * p[5] + p[6] * p[6]).sqrt();
    if (norm - 1.0).abs() > limits::UNIT_QUATERNION_TOL {
        return wire_err(
            Status::NotUnitQuaternion,
            format!("{what} quaternion [qw, qx, qy, qz] has norm {norm:.6}; normalise it"),
        );
    }
    Ok(())
}

impl RequestHeader {
    /// The listener id the daemon should wake after answering.
    pub fn listener(&self) -> u128 {
        self.listener_id[0] as u128 | ((self.listener_id[1] as u128) << 64)
    }

    pub fn set_listener(&mut self, id: u128) {
        self.listener_id = [id as u64, (id >> 64) as u64];
    }

    /// Writes `s` into the instruction field; errors if it does not fit.
    pub fn set_instruction(&mut self, s: &str) -> Result<(), WireError> {
        if s.len() > limits::MAX_INSTRUCTION_BYTES {
            return wire_err(
                Status::TooLarge,
                format!(
                    "instruction is {} bytes, at most {}",
                    s.len(),
                    limits::MAX_INSTRUCTION_BYTES
                ),
            );
        }
        self.instruction = [0; limits::MAX_INSTRUCTION_BYTES];
        self.instruction[..s.len()].copy_from_slice(s.as_bytes());
        self.instruction_len = s.len() as u16;
        self.flags &= !flags::EMBEDDING;
        Ok(())
    }

    /// Uses an embedding instead of text; errors if it does not fit.
    pub fn set_embedding(&mut self, e: &[f32]) -> Result<(), WireError> {
        if e.len() > EMBEDDING_DIM {
            return wire_err(
                Status::BadEmbedding,
                format!("embedding has {} values, at most {EMBEDDING_DIM}", e.len()),
            );
        }
        self.embedding = [0.0; EMBEDDING_DIM];
        self.embedding[..e.len()].copy_from_slice(e);
        self.embedding_len = e.len() as u16;
        self.flags |= flags::EMBEDDING;
        Ok(())
    }

    pub fn set_rack(&mut self, id: &str) -> Result<(), WireError> {
        Self::set_id("rack", id, &mut self.rack, &mut self.rack_len)
    }

    /// Names a known mug (`None` = unknown mug, its cloud serves GDC).
    pub fn set_known_mug(&mut self, id: Option<&str>) -> Result<(), WireError> {
        match id {
            Some(id) => {
                Self::set_id("mug", id, &mut self.mug, &mut self.mug_len)?;
                self.flags |= flags::KNOWN_MUG;
            }
            None => {
                self.mug = [0; limits::MAX_ID_BYTES];
                self.mug_len = 0;
                self.flags &= !flags::KNOWN_MUG;
            }
        }
        Ok(())
    }

    pub fn set_mug_pose(&mut self, pose: Option<PoseWire>) {
        match pose {
            Some(p) => {
                self.mug_pose = p;
                self.flags |= flags::MUG_POSE_KNOWN;
            }
            None => {
                self.mug_pose = IDENTITY;
                self.flags &= !flags::MUG_POSE_KNOWN;
            }
        }
    }

    fn set_id(
        what: &str,
        id: &str,
        dst: &mut [u8; limits::MAX_ID_BYTES],
        len: &mut u8,
    ) -> Result<(), WireError> {
        if id.is_empty() || id.len() > limits::MAX_ID_BYTES {
            return wire_err(
                Status::TooLarge,
                format!("{what} id `{id}` must be 1..={} bytes", limits::MAX_ID_BYTES),
            );
        }
        *dst = [0; limits::MAX_ID_BYTES];
        dst[..id.len()].copy_from_slice(id.as_bytes());
        *len = id.len() as u8;
        Ok(())
    }

    /// Checks every wire-level field against the contract's hard limits and
    /// borrows the decoded request. `max_points` lets a daemon impose a lower
    /// limit than [`limits::MAX_POINTS`].
    pub fn decode<'a>(
        &'a self,
        cloud: &'a [Point],
        max_points: usize,
    ) -> Result<DecodedRequest<'a>, WireError> {
        if self.version != WIRE_VERSION {
            return wire_err(
                Status::VersionMismatch,
                format!(
                    "request is wire version {}, this daemon speaks {WIRE_VERSION}; rebuild the client",
                    self.version
                ),
            );
        }
        if self.flags & !flags::ALL != 0 {
            return wire_err(
                Status::BadParameter,
                format!("unknown flag bits {:#06x}", self.flags & !flags::ALL),
            );
        }
        let max_points = max_points.min(limits::MAX_POINTS);
        let n = cloud.len();
        if n > max_points {
            return wire_err(Status::TooLarge, format!("{n} points, at most {max_points}"));
        }
        if n < limits::MIN_POINTS {
            return wire_err(
                Status::TooFewPoints,
                format!("{n} points, at least {}", limits::MIN_POINTS),
            );
        }
        // One lane pass serves the finite check and the workspace bound; the
        // point-by-point scans run only for a cloud it does not clear.
        let bounds = CloudBounds::of(cloud);
        if !bounds.within
            && let Some(i) = cloud.iter().position(|p| p.iter().any(|v| !v.is_finite()))
        {
            return wire_err(Status::NonFinite, format!("cloud point {i} is {:?}", cloud[i]));
        }
        check_pose("rack_pose", &self.rack_pose)?;
        let mug_pose = if self.flags & flags::MUG_POSE_KNOWN != 0 {
            check_pose("mug_pose", &self.mug_pose)?;
            Some(self.mug_pose)
        } else {
            None
        };
        check_cloud_workspace(cloud, &bounds, &self.rack_pose, mug_pose.as_ref())?;
        let rack = id_field("rack", &self.rack, self.rack_len as usize)?;
        let known_mug = if self.flags & flags::KNOWN_MUG != 0 {
            Some(id_field("mug", &self.mug, self.mug_len as usize)?)
        } else {
            None
        };
        let instruction = if self.flags & flags::EMBEDDING != 0 {
            let len = self.embedding_len as usize;
            if len != EMBEDDING_DIM {
                return wire_err(
                    Status::BadEmbedding,
                    format!(
                        "embedding_len {len}, must be {EMBEDDING_DIM} (the width of the daemon's encoder)"
                    ),
                );
            }
            let e = &self.embedding[..len];
            if let Some(i) = e.iter().position(|v| !v.is_finite()) {
                return wire_err(Status::NonFinite, format!("embedding[{i}] is {}", e[i]));
            }
            WireInstruction::Embedding(e)
        } else {
            let len = self.instruction_len as usize;
            if len > limits::MAX_INSTRUCTION_BYTES {
                return wire_err(
                    Status::TooLarge,
                    format!("instruction_len {len}, at most {}", limits::MAX_INSTRUCTION_BYTES),
                );
            }
            let text = core::str::from_utf8(&self.instruction[..len]).map_err(|e| WireError {
                status: Status::UngroundedInstruction,
                message: format!("instruction is not UTF-8 (at byte {})", e.valid_up_to()),
            })?;
            WireInstruction::Text(text)
        };
        let k = match self.k as usize {
            0 => None,
            k if k > limits::MAX_K => {
                return wire_err(
                    Status::BadParameter,
                    format!("k = {k}, at most {}", limits::MAX_K),
                );
            }
            k => Some(k),
        };
        let steps = match self.steps as usize {
            0 => None,
            s if s > limits::MAX_STEPS => {
                return wire_err(
                    Status::BadParameter,
                    format!("steps = {s}, at most {}", limits::MAX_STEPS),
                );
            }
            s => Some(s),
        };
        Ok(DecodedRequest {
            request_id: self.request_id,
            rack,
            rack_pose: self.rack_pose,
            mug_pose,
            known_mug,
            instruction,
            k,
            steps,
            seed: self.seed,
            skip_gdc: self.flags & flags::SKIP_GDC != 0,
            deadline_unix_ns: (self.deadline_unix_ns != 0).then_some(self.deadline_unix_ns),
            cloud,
        })
    }
}

/// Names of the services a daemon with base name `service` opens.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// Request-response: `[Point]` + [`RequestHeader`] → [`GoalResponse`].
    pub requests: String,
    /// Event: clients notify it after sending; the daemon's WaitSet listens.
    pub wake_daemon: String,
    /// Event: the daemon notifies a client's listener after answering.
    pub wake_clients: String,
    /// iceoryx2 node name of the daemon serving it: how a starting daemon
    /// finds a live rival (and an operator finds the daemon in `iox2 node list`).
    pub daemon_node: String,
}

impl ServiceNames {
    pub fn new(service: &str) -> ServiceNames {
        ServiceNames {
            requests: service.to_string(),
            wake_daemon: format!("{service}/wake_daemon"),
            wake_clients: format!("{service}/wake_clients"),
            daemon_node: format!("lhgd-daemon:{service}"),
        }
    }
}

// The layout of docs/WIRE.md, checked by the compiler. A failing assertion
// here means the wire changed: bump WIRE_VERSION and update the document.
const _: () = {
    assert!(offset_of!(RequestHeader, version) == 0);
    assert!(offset_of!(RequestHeader, flags) == 2);
    assert!(offset_of!(RequestHeader, k) == 4);
    assert!(offset_of!(RequestHeader, steps) == 6);
    assert!(offset_of!(RequestHeader, instruction_len) == 8);
    assert!(offset_of!(RequestHeader, embedding_len) == 10);
    assert!(offset_of!(RequestHeader, rack_len) == 12);
    assert!(offset_of!(RequestHeader, mug_len) == 13);
    assert!(offset_of!(RequestHeader, reserved) == 14);
    assert!(offset_of!(RequestHeader, request_id) == 16);
    assert!(offset_of!(RequestHeader, seed) == 24);
    assert!(offset_of!(RequestHeader, deadline_unix_ns) == 32);
    assert!(offset_of!(RequestHeader, listener_id) == 40);
    assert!(offset_of!(RequestHeader, rack_pose) == 56);
    assert!(offset_of!(RequestHeader, mug_pose) == 84);
    assert!(offset_of!(RequestHeader, rack) == 112);
    assert!(offset_of!(RequestHeader, mug) == 144);
    assert!(offset_of!(RequestHeader, instruction) == 176);
    assert!(offset_of!(RequestHeader, embedding) == 432);
    assert!(size_of::<RequestHeader>() == 1968);

    assert!(offset_of!(WireCandidate, goal) == 0);
    assert!(offset_of!(WireCandidate, delta) == 28);
    assert!(offset_of!(WireCandidate, c_gdc) == 56);
    assert!(offset_of!(WireCandidate, iterations) == 60);
    assert!(offset_of!(WireCandidate, overlap) == 62);
    assert!(offset_of!(WireCandidate, hook) == 63);
    assert!(size_of::<WireCandidate>() == 64);

    assert!(size_of::<WireTimings>() == 32);

    assert!(offset_of!(GoalResponse, version) == 0);
    assert!(offset_of!(GoalResponse, status) == 2);
    assert!(offset_of!(GoalResponse, count) == 4);
    assert!(offset_of!(GoalResponse, hook) == 6);
    assert!(offset_of!(GoalResponse, message_len) == 7);
    assert!(offset_of!(GoalResponse, request_id) == 8);
    assert!(offset_of!(GoalResponse, timings) == 16);
    assert!(offset_of!(GoalResponse, message) == 48);
    assert!(offset_of!(GoalResponse, hook_label) == 208);
    assert!(offset_of!(GoalResponse, candidates) == 224);
    assert!(size_of::<GoalResponse>() == 224 + 64 * 64);
};

#[cfg(test)]
mod tests {
    use super::*;

    fn good() -> (RequestHeader, Vec<Point>) {
        let mut h = RequestHeader::default();
        h.set_rack("rack_height").unwrap();
        h.set_instruction("place the mug on the higher rack").unwrap();
        h.set_mug_pose(Some([0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0]));
        h.k = 8;
        h.seed = 3;
        h.request_id = 42;
        (h, vec![[0.01, 0.02, 0.03]; 256])
    }

    fn status(h: &RequestHeader, c: &[Point]) -> Status {
        h.decode(c, limits::MAX_POINTS).unwrap_err().status
    }

    #[test]
    fn a_good_request_decodes_to_its_fields() {
        let (h, c) = good();
        let d = h.decode(&c, limits::MAX_POINTS).unwrap();
        assert_eq!(d.rack, "rack_height");
        assert_eq!(
            d.instruction,
            WireInstruction::Text("place the mug on the higher rack")
        );
        assert_eq!(d.k, Some(8));
        assert_eq!(d.steps, None);
        assert_eq!(d.mug_pose, Some([0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0]));
        assert_eq!(d.known_mug, None);
        assert_eq!(d.request_id, 42);
        assert_eq!(d.cloud.len(), 256);
        assert!(!d.skip_gdc);
    }

    #[test]
    fn each_wire_defect_gets_its_status() {
        let (h0, c0) = good();
        let mut h = h0;
        h.version = WIRE_VERSION + 1;
        assert_eq!(status(&h, &c0), Status::VersionMismatch);
        let mut h = h0;
        h.flags |= 1 << 12;
        assert_eq!(status(&h, &c0), Status::BadParameter);
        assert_eq!(status(&h0, &c0[..10]), Status::TooFewPoints);
        assert_eq!(h0.decode(&c0, 100).unwrap_err().status, Status::TooLarge);
        let mut c = c0.clone();
        c[17][1] = f32::NAN;
        assert_eq!(status(&h0, &c), Status::NonFinite);
        let mut h = h0;
        h.rack_pose[2] = f32::INFINITY;
        assert_eq!(status(&h, &c0), Status::NonFinite);
        let mut h = h0;
        h.mug_pose[3] = 0.5;
        assert_eq!(status(&h, &c0), Status::NotUnitQuaternion);
        let mut h = h0;
        h.rack_len = 0;
        assert_eq!(status(&h, &c0), Status::BadParameter);
        let mut h = h0;
        h.rack_len = 40;
        assert_eq!(status(&h, &c0), Status::TooLarge);
        let mut h = h0;
        h.rack[0] = 0xff;
        assert_eq!(status(&h, &c0), Status::BadParameter);
        let mut h = h0;
        h.instruction_len = 300;
        assert_eq!(status(&h, &c0), Status::TooLarge);
        let mut h = h0;
        h.instruction[0] = 0xc3; // a lone UTF-8 lead byte
        assert_eq!(status(&h, &c0), Status::UngroundedInstruction);
        let mut h = h0;
        h.k = (limits::MAX_K + 1) as u16;
        assert_eq!(status(&h, &c0), Status::BadParameter);
        let mut h = h0;
        h.steps = (limits::MAX_STEPS + 1) as u16;
        assert_eq!(status(&h, &c0), Status::BadParameter);
        let mut h = h0;
        h.flags |= flags::EMBEDDING;
        h.embedding_len = 0;
        assert_eq!(status(&h, &c0), Status::BadEmbedding);
        let mut h = h0;
        h.set_embedding(&[0.1; 384]).unwrap();
        h.embedding[5] = f32::NAN;
        assert_eq!(status(&h, &c0), Status::NonFinite);
        let mut h = h0;
        h.flags |= flags::KNOWN_MUG;
        assert_eq!(status(&h, &c0), Status::BadParameter);
        let mut h = h0;
        h.flags |= flags::EMBEDDING;
        h.embedding_len = 383;
        assert_eq!(status(&h, &c0), Status::BadEmbedding);
    }

    #[test]
    fn finite_extremes_are_outside_the_workspace() {
        let (h0, c0) = good();
        let mut c = c0.clone();
        c[5][0] = 1e20;
        assert_eq!(status(&h0, &c), Status::OutOfWorkspace);
        let mut c = c0.clone();
        c[5][2] = -100.5;
        assert_eq!(status(&h0, &c), Status::OutOfWorkspace);
        let mut h = h0;
        h.rack_pose[1] = 3e30;
        assert_eq!(status(&h, &c0), Status::OutOfWorkspace);
        let mut h = h0;
        h.mug_pose[0] = -1e20;
        assert_eq!(status(&h, &c0), Status::OutOfWorkspace);
        // A cloud two metres across is not one mug, with or without a pose.
        let mut c = c0.clone();
        c[0] = [2.0, 0.0, 0.0];
        let mut h = h0;
        h.set_mug_pose(None);
        assert_eq!(status(&h, &c), Status::OutOfWorkspace);
        // Points 1.5 m from the stated mug pose: a frame or unit mix-up.
        let mut h = h0;
        h.mug_pose[0] = 1.5;
        assert_eq!(status(&h, &c0), Status::OutOfWorkspace);
        // The bound itself is inside: 99 m away is a (strange) valid request.
        let mut h = h0;
        h.rack_pose[0] = 99.0;
        assert!(h.decode(&c0, limits::MAX_POINTS).is_ok());
        let c: Vec<Point> = c0.iter().map(|p| [p[0] + 99.5, p[1], p[2]]).collect();
        let mut h = h0;
        h.mug_pose[0] = 99.7;
        assert!(h.decode(&c, limits::MAX_POINTS).is_ok());
    }

    /// The lane pass must not change a single answer or message: clouds
    /// drawn around the workspace's edges (coordinates at ±100 m and one ulp
    /// beyond, spans and mug distances at about 1 m, NaN and infinities)
    /// get from `decode`'s path exactly what the point-by-point check gives.
    #[test]
    fn the_lane_pass_answers_as_the_point_by_point_check() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let edge = [
            100.0f32,
            100.0f32.next_up(),
            -100.0,
            (-100.0f32).next_down(),
            f32::NAN,
            f32::INFINITY,
        ];
        let (mut fast_ok, mut slow_paths) = (0, 0);
        for case in 0..4000 {
            let n = 1 + (next() * 60.0) as usize;
            let centre = [(next() - 0.5) as f32 * 200.0, (next() - 0.5) as f32 * 4.0, 0.3];
            let spread = [0.05, 0.5, 0.999, 1.0, 1.001, 2.0][case % 6] as f32;
            let mut cloud: Vec<Point> = (0..n)
                .map(|_| std::array::from_fn(|a| centre[a] + (next() - 0.5) as f32 * spread))
                .collect();
            if case % 5 == 0 {
                let i = (next() * n as f64) as usize % n;
                cloud[i][case % 3] = edge[(case / 5) % edge.len()];
            }
            let rack = [0.0, 0.0, (next() * 120.0) as f32, 1.0, 0.0, 0.0, 0.0];
            let mug = [
                centre[0] + (next() - 0.5) as f32 * spread * 1.5,
                centre[1],
                centre[2] + (next() - 0.5) as f32 * spread * 1.5,
                1.0,
                0.0,
                0.0,
                0.0,
            ];
            let mut mug = mug;
            let eps = (next() - 0.5) as f32 * 4e-6;
            let a = case % 3;
            if case % 7 == 1 {
                // A span within a few ulps of the bound.
                cloud[n - 1][a] = cloud[0][a] + limits::MAX_CLOUD_EXTENT_M * (1.0 + eps);
            } else if case % 7 == 3 {
                // One point within a few ulps of the distance bound, the rest near it.
                for p in cloud.iter_mut() {
                    *p = std::array::from_fn(|b| centre[b] + (next() - 0.5) as f32 * 1e-4);
                }
                mug[a] = cloud[0][a] - limits::MAX_CLOUD_EXTENT_M * (1.0 + eps);
            }
            let bounds = CloudBounds::of(&cloud);
            let finite = cloud.iter().all(|p| p.iter().all(|v| v.is_finite()));
            assert!(
                finite || !bounds.within,
                "case {case}: a non-finite point passed the lanes"
            );
            if !finite {
                continue;
            }
            for mug_pose in [None, Some(&mug)] {
                let lanes = check_cloud_workspace(&cloud, &bounds, &rack, mug_pose);
                let plain = check_workspace(cloud.iter().copied(), &rack, mug_pose);
                assert_eq!(lanes, plain, "case {case}, mug pose {mug_pose:?}");
                if bounds.surely_in_workspace(&rack, mug_pose) {
                    fast_ok += 1;
                } else {
                    slow_paths += 1;
                }
            }
        }
        // Both ways through the check were exercised.
        assert!(
            fast_ok > 1000 && slow_paths > 1000,
            "{fast_ok} fast, {slow_paths} slow"
        );
    }

    #[test]
    fn setters_refuse_what_does_not_fit() {
        let mut h = RequestHeader::default();
        assert_eq!(h.set_rack(&"r".repeat(33)).unwrap_err().status, Status::TooLarge);
        assert_eq!(
            h.set_instruction(&"x".repeat(257)).unwrap_err().status,
            Status::TooLarge
        );
        assert_eq!(
            h.set_embedding(&[0.0; 385]).unwrap_err().status,
            Status::BadEmbedding
        );
    }

    #[test]
    fn listener_id_round_trips() {
        let mut h = RequestHeader::default();
        let id = 0x0123_4567_89ab_cdef_fedc_ba98_7654_3210u128;
        h.set_listener(id);
        assert_eq!(h.listener(), id);
    }

    #[test]
    fn response_text_is_cut_at_a_char_boundary() {
        let msg = "é".repeat(100); // 200 bytes
        let r = GoalResponse::new(7, Status::UnknownRack, &msg);
        assert_eq!(r.message().len(), 160);
        assert!(r.message().chars().all(|c| c == 'é'));
        assert_eq!(r.status(), Some(Status::UnknownRack));
        let mut r = r;
        r.set_hook_label("higher");
        assert_eq!(r.hook_label(), "higher");
        r.count = 500;
        assert_eq!(r.candidates().len(), limits::MAX_K);
    }
}
