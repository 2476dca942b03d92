//! What a controller asks, and what it gets back, in plain Rust types.
//!
//! A [`GoalQuery`] becomes a wire [`RequestHeader`] plus the cloud; the same
//! `RequestHeader::decode` the daemon runs checks it before anything is sent,
//! so a malformed query fails here with the status the daemon would answer.

use lhgd_shared::wire::{GoalResponse, Point, RequestHeader, WireTimings, flags};
use lhgd_shared::{PoseWire, Status, limits};

/// How the instruction is given.
#[derive(Debug, Clone, PartialEq)]
pub enum Instruction {
    /// E.g. "place the mug on the higher rack".
    Text(String),
    /// An embedding from the encoder the daemon's weights were trained with.
    Embedding(Vec<f32>),
}

/// "Where should this mug go on that rack?"
#[derive(Debug, Clone, PartialEq)]
pub struct GoalQuery {
    /// Rack id as configured in the daemon.
    pub rack: String,
    /// World pose of the rack frame, `[x, y, z, qw, qx, qy, qz]`.
    pub rack_pose: PoseWire,
    /// World pose of the mug frame now, if known; else the daemon estimates it (DESIGN §3).
    pub mug_pose: Option<PoseWire>,
    /// A known mug id (its mesh then serves the collision checks).
    pub known_mug: Option<String>,
    pub instruction: Instruction,
    /// Observed mug cloud, world frame, metres. Leave empty with [`crate::Client::loan`].
    pub cloud: Vec<Point>,
    /// Candidates wanted; 0 = the daemon's default.
    pub k: usize,
    /// Sampler seed: the same seed gives the same goal poses.
    pub seed: u64,
    /// Return raw diffusion samples, scored but not corrected.
    pub skip_gdc: bool,
}

impl GoalQuery {
    /// A query with identity rack pose, unknown mug pose, daemon-default K, seed 0.
    pub fn new(rack: &str, instruction: &str, cloud: Vec<Point>) -> GoalQuery {
        GoalQuery {
            rack: rack.into(),
            rack_pose: lhgd_shared::wire::IDENTITY,
            mug_pose: None,
            known_mug: None,
            instruction: Instruction::Text(instruction.into()),
            cloud,
            k: 0,
            seed: 0,
            skip_gdc: false,
        }
    }

    /// The wire header for this query (everything but the cloud).
    pub fn header(&self, request_id: u64) -> Result<RequestHeader, RequestError> {
        let mut h = RequestHeader {
            request_id,
            seed: self.seed,
            rack_pose: self.rack_pose,
            ..RequestHeader::default()
        };
        if self.k > limits::MAX_K {
            return Err(RequestError {
                status: Status::BadParameter,
                message: format!("k = {}, at most {}", self.k, limits::MAX_K),
            });
        }
        h.k = self.k as u16;
        h.set_rack(&self.rack)?;
        h.set_mug_pose(self.mug_pose);
        h.set_known_mug(self.known_mug.as_deref())?;
        match &self.instruction {
            Instruction::Text(t) => h.set_instruction(t)?,
            Instruction::Embedding(e) => h.set_embedding(e)?,
        }
        if self.skip_gdc {
            h.flags |= flags::SKIP_GDC;
        }
        Ok(h)
    }

    /// The checks that need no knowledge of the daemon's racks or model —
    /// exactly the daemon's wire checks.
    pub fn validate(&self) -> Result<(), RequestError> {
        let h = self.header(0)?;
        h.decode(&self.cloud, limits::MAX_POINTS)?;
        Ok(())
    }
}

/// A query the client refuses to send, with the status the daemon would answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{status:?}: {message}")]
pub struct RequestError {
    pub status: Status,
    pub message: String,
}

impl From<lhgd_shared::wire::WireError> for RequestError {
    fn from(e: lhgd_shared::wire::WireError) -> Self {
        RequestError {
            status: e.status,
            message: e.message,
        }
    }
}

/// One ranked goal pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Goal pose of the mug frame, world, `[x, y, z, qw, qx, qy, qz]`.
    pub goal: PoseWire,
    /// ΔT: moves the observed points to their goal positions.
    pub delta: PoseWire,
    /// C_GDC, the rack coverage when lowered (higher is better).
    pub c_gdc: f32,
    /// True when the pose still overlaps the rack beyond the tolerance.
    pub overlap: bool,
    /// GDC correction iterations spent.
    pub iterations: u16,
    /// Index of the rack hook the pose hangs on.
    pub hook: u8,
}

/// The daemon's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalAnswer {
    pub request_id: u64,
    /// Ranked best first: collision-free ones (`!overlap`) first, then by C_GDC, descending.
    pub candidates: Vec<Candidate>,
    /// The hook the instruction chose (index, label), `None` for "any".
    pub hook: Option<(u8, String)>,
    /// False when the mug was sent without a mesh and its cloud shows no
    /// handle: the `overlap` flags cannot speak for the handle, and a goal
    /// may miss it — send a view that shows the handle.
    pub handle_seen: bool,
    /// Per-stage timings inside the daemon (µs).
    pub timings: WireTimings,
    /// Send to answer, measured by the client (µs).
    pub round_trip_us: u64,
}

impl GoalAnswer {
    pub(crate) fn from_wire(r: &GoalResponse, round_trip_us: u64) -> GoalAnswer {
        GoalAnswer {
            request_id: r.request_id,
            candidates: r
                .candidates()
                .iter()
                .map(|c| Candidate {
                    goal: c.goal,
                    delta: c.delta,
                    c_gdc: c.c_gdc,
                    overlap: c.overlap != 0,
                    iterations: c.iterations,
                    hook: c.hook,
                })
                .collect(),
            hook: (r.hook != lhgd_shared::wire::ANY_HOOK).then(|| (r.hook, r.hook_label().to_string())),
            handle_seen: r.timings.answer_flags & lhgd_shared::wire::answer_flags::HANDLE_NOT_SEEN == 0,
            timings: r.timings,
            round_trip_us,
        }
    }

    /// The best collision-free candidate, if any.
    pub fn best(&self) -> Option<&Candidate> {
        self.candidates.iter().find(|c| !c.overlap)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good() -> GoalQuery {
        GoalQuery {
            rack_pose: [0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            mug_pose: Some([0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0]),
            k: 8,
            seed: 1,
            ..GoalQuery::new(
                "rack_height",
                "place the mug on the higher rack",
                vec![[0.01, 0.02, 0.03]; 1024],
            )
        }
    }

    #[test]
    fn a_good_query_passes_and_encodes_its_fields() {
        let q = good();
        assert_eq!(q.validate(), Ok(()));
        let h = q.header(5).unwrap();
        let d = h.decode(&q.cloud, limits::MAX_POINTS).unwrap();
        assert_eq!(d.rack, "rack_height");
        assert_eq!(d.k, Some(8));
        assert_eq!(d.request_id, 5);
        assert_eq!(d.mug_pose, q.mug_pose);
    }

    #[test]
    fn each_defect_gets_its_status() {
        let status = |q: GoalQuery| q.validate().unwrap_err().status;
        let mut q = good();
        q.cloud[17][1] = f32::NAN;
        assert_eq!(status(q), Status::NonFinite);
        let mut q = good();
        q.cloud.truncate(10);
        assert_eq!(status(q), Status::TooFewPoints);
        let mut q = good();
        q.cloud = vec![[0.0; 3]; limits::MAX_POINTS + 1];
        assert_eq!(status(q), Status::TooLarge);
        let mut q = good();
        q.mug_pose = Some([0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0]);
        assert_eq!(status(q), Status::NotUnitQuaternion);
        let mut q = good();
        q.rack_pose[0] = f32::INFINITY;
        assert_eq!(status(q), Status::NonFinite);
        let mut q = good();
        q.k = 65;
        assert_eq!(status(q), Status::BadParameter);
        let mut q = good();
        q.instruction = Instruction::Text("x".repeat(limits::MAX_INSTRUCTION_BYTES + 1));
        assert_eq!(status(q), Status::TooLarge);
        let mut q = good();
        q.known_mug = Some(String::new());
        assert_eq!(status(q), Status::TooLarge);
        let mut q = good();
        q.instruction = Instruction::Embedding(vec![0.0; 500]);
        assert_eq!(status(q), Status::BadEmbedding);
    }

    #[test]
    fn an_answer_says_when_the_cloud_showed_no_handle() {
        let mut r = GoalResponse::new(7, lhgd_shared::Status::Ok, "");
        assert!(GoalAnswer::from_wire(&r, 0).handle_seen);
        r.timings.answer_flags = lhgd_shared::wire::answer_flags::HANDLE_NOT_SEEN;
        assert!(!GoalAnswer::from_wire(&r, 0).handle_seen);
        // Bits this client does not know are ignored.
        r.timings.answer_flags = 1 << 7;
        assert!(GoalAnswer::from_wire(&r, 0).handle_seen);
    }
}
