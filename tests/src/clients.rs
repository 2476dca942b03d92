//! Queries, malformations and answer checks shared by the test client
//! process and the in-process tests.

use std::sync::OnceLock;

use lhgd_client::{GoalAnswer, GoalQuery, Instruction};
use lhgd_engine::geometry::{Vec3, pose, pose_to_array, random_rotation};
use lhgd_engine::scene::AssetLibrary;
use lhgd_shared::wire::{Point, RequestHeader, flags};
use lhgd_shared::{Status, WIRE_VERSION};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::committed_assets;

/// The committed asset library, loaded once per process.
pub fn assets() -> &'static AssetLibrary {
    static A: OnceLock<AssetLibrary> = OnceLock::new();
    A.get_or_init(|| AssetLibrary::load(&committed_assets()).expect("committed assets load"))
}

/// A valid query for `rack_height`: a shipped mug at a random pose, its
/// surface cloud in the world frame, alternating "higher"/"lower".
pub fn mug_query(seed: u64, points: usize, k: usize) -> GoalQuery {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let ids = ["mug_train_000", "mug_unseen_000"];
    let id = ids[(seed % 2) as usize];
    let mug = assets().mug(id).expect("shipped mug");
    let at = Vec3::new(
        rng.random_range(0.2..0.4),
        rng.random_range(-0.2..0.2),
        rng.random_range(0.05..0.2),
    );
    let mug_pose = pose(random_rotation(&mut rng), at);
    let cloud: Vec<Point> = mug
        .sample_cloud(points, &mut rng)
        .into_iter()
        .map(|p| mug_pose.transform_point(p).to_array())
        .collect();
    let instruction = if seed.is_multiple_of(3) {
        "place the mug on the lower rack"
    } else {
        "place the mug on the higher rack"
    };
    GoalQuery {
        rack_pose: [0.6, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        mug_pose: Some(pose_to_array(&mug_pose)),
        known_mug: (seed % 4 != 1).then(|| id.to_string()),
        k,
        seed,
        ..GoalQuery::new("rack_height", instruction, cloud)
    }
}

/// Checks an answer is usable: the asked count, finite unit poses, ranked
/// (collision-free first, then — a known mug — C_GDC descending), the grounded hook.
pub fn check_answer(a: &GoalAnswer, q: &GoalQuery) -> Result<(), String> {
    if q.k > 0 && a.candidates.len() != q.k {
        return Err(format!("{} candidates, asked {}", a.candidates.len(), q.k));
    }
    for (i, c) in a.candidates.iter().enumerate() {
        for p in [&c.goal, &c.delta] {
            if p.iter().any(|v| !v.is_finite()) {
                return Err(format!("candidate {i} has a non-finite pose {p:?}"));
            }
            let n = (p[3] * p[3] + p[4] * p[4] + p[5] * p[5] + p[6] * p[6]).sqrt();
            if (n - 1.0).abs() > 1e-3 {
                return Err(format!("candidate {i} quaternion norm {n}"));
            }
        }
        if !(c.c_gdc.is_finite() && (0.0..=1.0 + 1e-4).contains(&c.c_gdc)) {
            return Err(format!("candidate {i} C_GDC {}", c.c_gdc));
        }
        if c.hook > 1 {
            return Err(format!("candidate {i} on hook {}", c.hook));
        }
    }
    // Within the free (or the overlapping) candidates a known mug's are in
    // C_GDC order; an unknown mug's put those threaded through its completed
    // handle first, which the wire does not carry (WIRE.md, "Ranking").
    let by_c_gdc = q.known_mug.is_some();
    for w in a.candidates.windows(2) {
        let ordered = (!w[0].overlap && w[1].overlap)
            || (w[0].overlap == w[1].overlap && (!by_c_gdc || w[0].c_gdc >= w[1].c_gdc));
        if !ordered {
            return Err(format!("not ranked: {:?} before {:?}", w[0], w[1]));
        }
    }
    let want = match &q.instruction {
        Instruction::Text(t) if t.contains("lower") => "lower",
        Instruction::Text(t) if t.contains("higher") => "higher",
        _ => return Ok(()),
    };
    match &a.hook {
        Some((_, label)) if label == want => Ok(()),
        other => Err(format!("grounded hook {other:?}, instruction asked `{want}`")),
    }
}

/// Ways to break a request on the wire, each with the status it must get.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Malformation {
    WrongVersion,
    UnknownFlags,
    NanInCloud,
    TooFewPoints,
    TooManyPoints,
    NotUnitQuaternion,
    InfiniteRackPose,
    EmptyRackId,
    UnknownRack,
    UnknownMug,
    Ungrounded,
    HookNotOnRack,
    InstructionLengthOverflow,
    NotUtf8Instruction,
    EmbeddingWrongSize,
    KTooLarge,
    StepsNotConfigured,
    HugeCloudPoint,
    HugeMugPose,
    HugeRackPose,
    WideCloud,
    ExtremeEmbedding,
    UnknownListener,
    PastDeadline,
    NoPoseNoHandle,
    EmptyMugId,
}

impl Malformation {
    pub const ALL: [Malformation; 26] = [
        Malformation::WrongVersion,
        Malformation::UnknownFlags,
        Malformation::NanInCloud,
        Malformation::TooFewPoints,
        Malformation::TooManyPoints,
        Malformation::NotUnitQuaternion,
        Malformation::InfiniteRackPose,
        Malformation::EmptyRackId,
        Malformation::UnknownRack,
        Malformation::UnknownMug,
        Malformation::Ungrounded,
        Malformation::HookNotOnRack,
        Malformation::InstructionLengthOverflow,
        Malformation::NotUtf8Instruction,
        Malformation::EmbeddingWrongSize,
        Malformation::KTooLarge,
        Malformation::StepsNotConfigured,
        Malformation::HugeCloudPoint,
        Malformation::HugeMugPose,
        Malformation::HugeRackPose,
        Malformation::WideCloud,
        Malformation::ExtremeEmbedding,
        Malformation::UnknownListener,
        Malformation::PastDeadline,
        Malformation::NoPoseNoHandle,
        Malformation::EmptyMugId,
    ];

    /// The status the daemon must answer (for a daemon on `configs/small.toml`).
    pub fn expected(self) -> Status {
        use Malformation::*;
        match self {
            WrongVersion => Status::VersionMismatch,
            UnknownFlags | KTooLarge | StepsNotConfigured | EmptyRackId | EmptyMugId | UnknownListener => {
                Status::BadParameter
            }
            HugeCloudPoint | HugeMugPose | HugeRackPose | WideCloud => Status::OutOfWorkspace,
            PastDeadline => Status::DeadlineExceeded,
            NoPoseNoHandle => Status::PoseNotEstimable,
            NotUtf8Instruction => Status::UngroundedInstruction,
            NanInCloud | InfiniteRackPose => Status::NonFinite,
            TooFewPoints => Status::TooFewPoints,
            TooManyPoints | InstructionLengthOverflow => Status::TooLarge,
            NotUnitQuaternion => Status::NotUnitQuaternion,
            UnknownRack => Status::UnknownRack,
            UnknownMug => Status::UnknownMug,
            Ungrounded => Status::UngroundedInstruction,
            HookNotOnRack => Status::HookNotOnRack,
            EmbeddingWrongSize | ExtremeEmbedding => Status::BadEmbedding,
        }
    }

    /// The broken header and cloud for a valid `q`.
    pub fn apply(self, q: &GoalQuery, request_id: u64) -> (RequestHeader, Vec<Point>) {
        let mut h = q.header(request_id).expect("a valid query encodes");
        let mut cloud = q.cloud.clone();
        use Malformation::*;
        match self {
            WrongVersion => h.version = WIRE_VERSION + 7,
            UnknownFlags => h.flags |= 1 << 9,
            NanInCloud => {
                let mid = cloud.len() / 2;
                cloud[mid][1] = f32::NAN;
            }
            TooFewPoints => cloud.truncate(10),
            TooManyPoints => cloud = vec![cloud[0]; 3000],
            NotUnitQuaternion => {
                h.flags |= flags::MUG_POSE_KNOWN;
                h.mug_pose = [0.0, 0.0, 0.0, 0.3, 0.3, 0.0, 0.0];
            }
            InfiniteRackPose => h.rack_pose[1] = f32::INFINITY,
            EmptyRackId => h.rack_len = 0,
            UnknownRack => h.set_rack("rack_red").unwrap(),
            UnknownMug => h.set_known_mug(Some("mug_nobody")).unwrap(),
            Ungrounded => h.set_instruction("place the mug on the red rack").unwrap(),
            HookNotOnRack => h.set_instruction("place the mug on the longer rack").unwrap(),
            InstructionLengthOverflow => h.instruction_len = 9999,
            NotUtf8Instruction => {
                h.instruction[0] = 0xff;
                h.instruction_len = h.instruction_len.max(1);
            }
            EmbeddingWrongSize => h.set_embedding(&[0.1; 10]).unwrap(),
            KTooLarge => h.k = 60,
            StepsNotConfigured => h.steps = 999,
            HugeCloudPoint => {
                let mid = cloud.len() / 3;
                cloud[mid][0] = 1e20;
            }
            HugeMugPose => {
                h.flags |= flags::MUG_POSE_KNOWN;
                h.mug_pose[2] = -1e20;
            }
            HugeRackPose => h.rack_pose[0] = 3e38,
            WideCloud => cloud[0][1] += 2.0,
            ExtremeEmbedding => h.set_embedding(&[1e38; 384]).unwrap(),
            UnknownListener => h.set_listener(0x000b_ad1d),
            PastDeadline => h.deadline_unix_ns = 1,
            NoPoseNoHandle => {
                // A bare cylinder wall: no handle, so no frame can be estimated.
                h.set_mug_pose(None);
                let n = cloud.len();
                cloud = (0..n)
                    .map(|i| {
                        let a = i as f32 * 0.37;
                        [0.3 + 0.04 * a.cos(), 0.04 * a.sin(), 0.1 + (i % 50) as f32 * 2e-3]
                    })
                    .collect();
            }
            EmptyMugId => {
                h.flags |= flags::KNOWN_MUG;
                h.mug_len = 0;
            }
        }
        (h, cloud)
    }
}
