//! lhgd-shared: what the daemon and every client must agree on — limits,
//! status codes, the pose layout and service names. No maths, no burn: this is
//! the one crate a foreign (e.g. Python) client has to mirror.
//!
//! [`wire`] holds the zero-copy request/response types exchanged over
//! iceoryx2; the codes and limits below are their contract.

pub mod frame;
pub mod wire;

/// Version of the wire contract. A request with another version is rejected
/// with [`Status::VersionMismatch`].
pub const WIRE_VERSION: u16 = 1;

/// Default iceoryx2 service name of the daemon.
pub const DEFAULT_SERVICE: &str = "lhgd/goal_pose";

/// A pose on the wire: `[x, y, z, qw, qx, qy, qz]`, metres, unit quaternion.
pub type PoseWire = [f32; 7];

/// Hard limits of the wire contract (a daemon may configure lower ones).
pub mod limits {
    /// Most points in one observed mug cloud.
    pub const MAX_POINTS: usize = 16_384;
    /// Fewest points the model can encode meaningfully.
    pub const MIN_POINTS: usize = 64;
    /// Most candidates per request.
    pub const MAX_K: usize = 64;
    /// Candidates a daemon returns when a request leaves `k` at 0 and its
    /// config does not set `request.default_k` (what `lhgd eval` reports as
    /// "the daemon's default").
    pub const DEFAULT_K: usize = 32;
    /// Most reverse-diffusion steps a request may ask for.
    pub const MAX_STEPS: usize = 1000;
    /// Longest instruction in bytes (UTF-8).
    pub const MAX_INSTRUCTION_BYTES: usize = 256;
    /// Longest rack or mug id in bytes.
    pub const MAX_ID_BYTES: usize = 32;
    /// Workspace bound: no point or pose translation may lie farther than
    /// this from the world origin, in any coordinate (metres). A robot cell is
    /// metres across; beyond this the numbers are a unit or frame bug.
    pub const MAX_COORDINATE_M: f32 = 100.0;
    /// The cloud must fit in an axis-aligned box of this side (metres), and,
    /// with a known mug pose, lie within this distance of the mug frame's
    /// origin: a mug is ~0.1 m, so anything larger is not one mug.
    pub const MAX_CLOUD_EXTENT_M: f32 = 1.0;
    /// A pose's quaternion counts as unit when its norm is within this of 1
    /// (the one tolerance of the wire, the engine and the client).
    pub const UNIT_QUATERNION_TOL: f32 = 1e-3;
}

/// Outcome of a request. Every error a user can cause has its own code, so a
/// controller can react without parsing text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u16)]
pub enum Status {
    Ok = 0,
    VersionMismatch = 1,
    /// A size field exceeds its limit (points, K, instruction, ids).
    TooLarge = 2,
    /// Fewer points than [`limits::MIN_POINTS`].
    TooFewPoints = 3,
    /// NaN or infinity in the cloud or a pose.
    NonFinite = 4,
    /// A pose quaternion is not unit length.
    NotUnitQuaternion = 5,
    UnknownRack = 6,
    UnknownMug = 7,
    /// The instruction cannot be grounded (e.g. "the red rack").
    UngroundedInstruction = 8,
    /// The instruction names a hook this rack does not have.
    HookNotOnRack = 9,
    /// A supplied instruction embedding is of the wrong size or out of distribution.
    BadEmbedding = 10,
    /// K or steps is zero or above the daemon's limit.
    BadParameter = 11,
    /// The deadline passed before the answer was ready.
    DeadlineExceeded = 12,
    /// The request queue is full; retry later.
    Busy = 13,
    /// The daemon is shutting down.
    ShuttingDown = 14,
    /// A bug inside the daemon, confined to this request; the daemon and the
    /// request's batch mates serve on.
    Internal = 15,
    /// A coordinate or the cloud's size is outside the workspace bound
    /// ([`limits::MAX_COORDINATE_M`], [`limits::MAX_CLOUD_EXTENT_M`]).
    OutOfWorkspace = 16,
    /// No mug pose was given and none could be estimated from the cloud.
    PoseNotEstimable = 17,
    /// The request's own numbers made the model or the correction produce
    /// non-finite values; it fails the same way every time.
    Unplannable = 18,
    /// Only from `lhgd-gateway`: the daemon behind it is not running or
    /// went away (the gateway reconnects by itself once it is back).
    DaemonUnavailable = 19,
}

impl Status {
    pub const ALL: [Status; 20] = [
        Status::Ok,
        Status::VersionMismatch,
        Status::TooLarge,
        Status::TooFewPoints,
        Status::NonFinite,
        Status::NotUnitQuaternion,
        Status::UnknownRack,
        Status::UnknownMug,
        Status::UngroundedInstruction,
        Status::HookNotOnRack,
        Status::BadEmbedding,
        Status::BadParameter,
        Status::DeadlineExceeded,
        Status::Busy,
        Status::ShuttingDown,
        Status::Internal,
        Status::OutOfWorkspace,
        Status::PoseNotEstimable,
        Status::Unplannable,
        Status::DaemonUnavailable,
    ];

    /// The code on the wire.
    pub fn code(self) -> u16 {
        self as u16
    }

    /// Decode a wire code; `None` for codes this version does not know.
    pub fn from_code(code: u16) -> Option<Status> {
        Status::ALL.get(code as usize).copied()
    }

    /// One-line meaning, for logs and client errors.
    pub fn describe(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::VersionMismatch => "wire version mismatch: rebuild the client against this daemon",
            Status::TooLarge => "a field exceeds its size limit",
            Status::TooFewPoints => "the mug cloud has too few points",
            Status::NonFinite => "NaN or infinity in the cloud or a pose",
            Status::NotUnitQuaternion => "a pose quaternion is not unit length",
            Status::UnknownRack => "unknown rack id",
            Status::UnknownMug => "unknown mug id",
            Status::UngroundedInstruction => "the instruction cannot be grounded",
            Status::HookNotOnRack => "the instruction names a hook this rack does not have",
            Status::BadEmbedding => "the instruction embedding is malformed or out of distribution",
            Status::BadParameter => "a parameter is out of range (K, steps, flags, ids, listener id)",
            Status::DeadlineExceeded => "deadline exceeded",
            Status::Busy => "request queue full, retry later",
            Status::ShuttingDown => "daemon shutting down",
            Status::Internal => "internal error in the daemon (a bug; reported in its log)",
            Status::OutOfWorkspace => "a coordinate or the cloud's extent is outside the workspace bound",
            Status::PoseNotEstimable => "no mug pose given and none could be estimated from the cloud",
            Status::Unplannable => "the request's numbers make the model produce non-finite values",
            Status::DaemonUnavailable => "the gateway reaches no lhgd-daemon (not running or restarting)",
        }
    }

    /// Whether retrying the same request can succeed. Only load, time and
    /// lifecycle statuses are; `Internal` is a bug, and the same request is
    /// likely to meet it again (gRPC's INTERNAL is not retried either).
    pub fn is_transient(self) -> bool {
        matches!(
            self,
            Status::Busy | Status::DeadlineExceeded | Status::ShuttingDown | Status::DaemonUnavailable
        )
    }

    /// The name as written in docs/WIRE.md (the variant's name).
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "Ok",
            Status::VersionMismatch => "VersionMismatch",
            Status::TooLarge => "TooLarge",
            Status::TooFewPoints => "TooFewPoints",
            Status::NonFinite => "NonFinite",
            Status::NotUnitQuaternion => "NotUnitQuaternion",
            Status::UnknownRack => "UnknownRack",
            Status::UnknownMug => "UnknownMug",
            Status::UngroundedInstruction => "UngroundedInstruction",
            Status::HookNotOnRack => "HookNotOnRack",
            Status::BadEmbedding => "BadEmbedding",
            Status::BadParameter => "BadParameter",
            Status::DeadlineExceeded => "DeadlineExceeded",
            Status::Busy => "Busy",
            Status::ShuttingDown => "ShuttingDown",
            Status::Internal => "Internal",
            Status::OutOfWorkspace => "OutOfWorkspace",
            Status::PoseNotEstimable => "PoseNotEstimable",
            Status::Unplannable => "Unplannable",
            Status::DaemonUnavailable => "DaemonUnavailable",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_dense_unique_and_round_trip() {
        for (i, s) in Status::ALL.iter().enumerate() {
            assert_eq!(s.code() as usize, i, "{s:?}");
            assert_eq!(Status::from_code(s.code()), Some(*s));
            assert!(!s.describe().is_empty());
        }
        assert_eq!(Status::from_code(Status::ALL.len() as u16), None);
    }

    #[test]
    fn only_load_and_timing_errors_are_transient() {
        assert!(Status::Busy.is_transient());
        assert!(!Status::UngroundedInstruction.is_transient());
        assert!(!Status::NonFinite.is_transient());
        assert!(!Status::Internal.is_transient());
        assert!(!Status::Unplannable.is_transient());
    }

    #[test]
    fn names_are_the_variant_names() {
        for s in Status::ALL {
            assert_eq!(format!("{s:?}"), s.name());
        }
    }
}
