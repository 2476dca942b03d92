//! The one code path from requests to ranked goal poses (DESIGN §3, §9): the
//! daemon, the in-process benchmarks and evaluation all call [`Pipeline::plan`].
//!
//! validate → observed cloud into the mug frame (the request's mug pose, or one
//! estimated from the cloud, `estimate`) →
//! instruction grounding → one batched reverse diffusion over all candidates
//! of all queries → GDC correction and C_GDC per candidate (parallel) → rank →
//! goal poses and ΔT in the world frame, with per-stage timings.

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Instant;

use burn::prelude::Device;
use lhgd_shared::{Status, limits};
use rayon::prelude::*;

use crate::gdc::{GdcError, GdcParams, MugModel, Scored, correct_and_rank, score_only};
use crate::geometry::{Pose, Real, Vec3, compose, inverse, pose_to_array};
use crate::language::{EmbeddingTable, LanguageError, RackFacts, ground};
use crate::model::hook_frame::{hook_descriptor, hook_frame};
use crate::model::{self, Conditioning, ModelError, Prepared, Sampler};
use crate::scene::{AssetLibrary, Rack, SceneError};
use crate::schedule::hybrid::DiffusionError;

/// What the pipeline is built from (the daemon maps its TOML onto this).
#[derive(Debug, Clone)]
pub struct PipelineConfig {
    pub assets: PathBuf,
    pub weights: PathBuf,
    /// Racks served, by id (the paper's racks or the rack family's); empty =
    /// the paper's racks of the assets.
    pub racks: Vec<String>,
    /// More racks served, as paths to rack JSON files (`lhgd rack import`'s
    /// output), loaded under their own ids.
    pub rack_files: Vec<PathBuf>,
    /// Mugs a query may name as known; `["*"]` = all.
    pub known_mugs: Vec<String>,
    /// Reverse-diffusion steps (≤ the trained T); `None` = as trained.
    pub steps: Option<usize>,
    pub gdc: GdcParams,
    pub max_k: usize,
    pub max_points: usize,
    /// Test hook: panic inside the GDC stage of any query with this seed, to
    /// prove a panic stays that query's own. No config file or flag sets it.
    pub inject_gdc_panic_seed: Option<u64>,
}

impl PipelineConfig {
    /// All racks, all mugs known, steps as trained, default GDC, no extra unknown-mug margin,
    /// the wire limits — what the CLI tools and benches use.
    pub fn defaults(assets: PathBuf, weights: PathBuf) -> PipelineConfig {
        PipelineConfig {
            assets,
            weights,
            racks: vec![],
            rack_files: vec![],
            known_mugs: vec!["*".into()],
            steps: None,
            gdc: GdcParams::default(),
            max_k: limits::MAX_K,
            max_points: limits::MAX_POINTS,
            inject_gdc_panic_seed: None,
        }
    }
}

/// How a query states its instruction.
#[derive(Debug, Clone, PartialEq)]
pub enum Instruction {
    Text(String),
    /// An embedding from the encoder the weights were trained with.
    Embedding(Vec<f32>),
}

/// One request.
#[derive(Debug, Clone)]
pub struct GoalQuery {
    pub rack: String,
    /// World pose of the rack frame.
    pub rack_pose: Pose,
    /// World pose of the mug frame now (DESIGN §3).
    pub mug_pose: Option<Pose>,
    pub known_mug: Option<String>,
    pub instruction: Instruction,
    /// Observed mug cloud, world frame.
    pub cloud: Vec<Vec3>,
    pub k: usize,
    pub seed: u64,
    /// Return the raw samples, scored but not corrected.
    pub skip_gdc: bool,
    /// Past this instant the query stops costing CPU: it is checked before
    /// the diffusion, after it, and between GDC iterations, and answered
    /// [`PlanError::DeadlineExceeded`]. `None` = no deadline.
    pub deadline: Option<Instant>,
}

/// One ranked answer candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Goal pose of the mug frame, world.
    pub goal: Pose,
    /// Moves the observed points to their goal positions: goal_points = ΔT · observed.
    pub delta: Pose,
    pub c_gdc: Real,
    pub overlap: bool,
    pub iterations: usize,
    /// Index (in the rack's hooks) of the hook nearest the handle.
    pub hook: usize,
}

/// Microseconds per stage (wall time).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timings {
    /// Validation (and an unknown mug's completion) of all queries of the
    /// call, which run side by side: the same for each of them.
    pub validate_us: u64,
    /// Encoding all queries of the call (side by side): the same for each.
    pub encode_us: u64,
    /// The batched diffusion, shared by all queries of the call.
    pub diffusion_us: u64,
    /// This query's own GDC (its batch mates' may run beside it).
    pub gdc_us: u64,
    /// From the call's start to this query's answer.
    pub total_us: u64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GoalAnswer {
    pub candidates: Vec<Candidate>,
    /// The grounded hook, `None` for "any hook".
    pub hook: Option<String>,
    /// False when the mug is unknown and its cloud shows no handle
    /// ([`crate::completion::CompletedMug::handle_seen`]): the overlap
    /// flags then cannot speak for the handle, and a goal may miss it.
    pub handle_seen: bool,
    pub timings: Timings,
}

/// A size a request can exceed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    CloudPoints,
    InstructionBytes,
}

impl std::fmt::Display for Quantity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Quantity::CloudPoints => "cloud points",
            Quantity::InstructionBytes => "instruction bytes",
        })
    }
}

/// A field of a request (or derived from one) that must be finite or unit length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    CloudPoint(usize),
    RackPose,
    MugPose,
    /// The pose estimated from the cloud when none was given.
    EstimatedMugPose,
}

impl std::fmt::Display for Field {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Field::CloudPoint(i) => write!(f, "cloud point {i}"),
            Field::RackPose => f.write_str("rack_pose"),
            Field::MugPose => f.write_str("mug_pose"),
            Field::EstimatedMugPose => f.write_str("the estimated mug_pose"),
        }
    }
}

/// Where in the pipeline a deadline passed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    BeforeDiffusion,
    AfterDiffusion,
    Gdc,
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Stage::BeforeDiffusion => "before the diffusion",
            Stage::AfterDiffusion => "after the diffusion",
            Stage::Gdc => "during the GDC correction",
        })
    }
}

/// Why a valid request can never be planned (the same every time it is sent).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Unplannable {
    #[error(
        "fewer than 16 of the cloud's {points} points have {min_neighbours} neighbours within {radius_mm} mm, too sparse to model the mug"
    )]
    TooSparse {
        points: usize,
        min_neighbours: usize,
        radius_mm: Real,
    },
    /// The network's output was not finite (its message names the step).
    #[error("{0}")]
    NonFiniteNetworkOutput(String),
    #[error("a corrected goal pose is not finite")]
    NonFiniteGoal,
}

/// Why a query got no answer; each maps to a wire [`Status`] in
/// [`PlanError::status`], the one place that mapping lives.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("{found} {what}, at most {max}")]
    TooLarge {
        what: Quantity,
        found: usize,
        max: usize,
    },
    #[error("mug cloud has {found} points, at least {min} are needed")]
    TooFewPoints { found: usize, min: usize },
    #[error("{0} is not finite")]
    NonFinite(Field),
    #[error("{0} quaternion is not unit length")]
    NotUnit(Field),
    #[error("unknown rack `{id}`; served racks: {}", valid.join(", "))]
    UnknownRack { id: String, valid: Vec<String> },
    #[error("unknown mug `{id}`; known mugs: {}", valid.join(", "))]
    UnknownMug { id: String, valid: Vec<String> },
    #[error(transparent)]
    Language(#[from] LanguageError),
    #[error("k = {k}, must be in 1..={max}")]
    BadK { k: usize, max: usize },
    #[error("{}", .0.message)]
    OutOfWorkspace(lhgd_shared::wire::WireError),
    #[error(
        "no mug pose given and none could be estimated from the cloud: {0}; send the mug pose, or a cloud that shows the handle"
    )]
    PoseNotEstimable(#[from] crate::estimate::EstimateError),
    #[error("{0}; the request fails the same way every time: check its cloud and poses (units: metres)")]
    Unplannable(#[from] Unplannable),
    #[error("deadline passed {0}")]
    DeadlineExceeded(Stage),
    /// A bug of the daemon or engine, confined to the request that met it.
    #[error("internal error: {0}")]
    Internal(String),
}

impl PlanError {
    pub fn status(&self) -> Status {
        match self {
            PlanError::TooLarge { .. } => Status::TooLarge,
            PlanError::TooFewPoints { .. } => Status::TooFewPoints,
            PlanError::NonFinite(_) => Status::NonFinite,
            PlanError::NotUnit(_) => Status::NotUnitQuaternion,
            PlanError::UnknownRack { .. } => Status::UnknownRack,
            PlanError::UnknownMug { .. } => Status::UnknownMug,
            PlanError::Language(LanguageError::Ungrounded { .. }) => Status::UngroundedInstruction,
            PlanError::Language(LanguageError::HookNotOnRack { .. }) => Status::HookNotOnRack,
            PlanError::Language(LanguageError::BadEmbedding(_)) => Status::BadEmbedding,
            PlanError::BadK { .. } => Status::BadParameter,
            PlanError::OutOfWorkspace(_) => Status::OutOfWorkspace,
            PlanError::PoseNotEstimable(_) => Status::PoseNotEstimable,
            PlanError::Unplannable(_) => Status::Unplannable,
            PlanError::DeadlineExceeded(_) => Status::DeadlineExceeded,
            PlanError::Internal(_) => Status::Internal,
        }
    }
}

/// Why a pipeline could not be built.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Table(#[from] crate::language::TableError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("{0}")]
    Config(String),
}

/// Loaded assets, model, tables and GDC models: everything `plan` needs.
pub struct Pipeline {
    pub config: PipelineConfig,
    pub assets: AssetLibrary,
    pub table: EmbeddingTable,
    pub sampler: Sampler,
    /// The racks served, with what grounding knows of each.
    served: Vec<Served>,
    racks: Vec<String>,
    /// Known mugs' GDC models. With `known_mugs = ["*"]` each is built on the
    /// first request that names it (the library holds hundreds of mugs and a
    /// model takes ~15 ms); a listed mug is built at load.
    known: HashMap<String, OnceLock<MugModel>>,
}

/// A query's parts in the shared diffusion batch: (index in the batch, the
/// hook the part is conditioned on, `None` for a sentence model).
type QueryParts = Vec<(usize, Option<usize>)>;

/// A query's encoded parts for the shared diffusion, each with its hook ([`Pipeline::prepare`]).
type Encoded = Vec<(Prepared, Option<usize>)>;

/// A served rack and what requests read of it, computed once at load: its
/// hooks' facts (grounding), and each hook's frame and descriptor (a
/// rack-general model's conditioning).
struct Served {
    rack: Rack,
    facts: RackFacts,
    frames: Vec<Pose>,
    descriptors: Vec<Vec<f32>>,
}

/// A query that passed validation, with its mug-frame cloud and grounding.
struct Valid {
    rack: usize,
    mug_pose: Pose,
    /// The frame the network and GDC work in, as a pose in `mug_pose`'s
    /// frame: an unknown mug's completion frame, else the identity.
    frame: Pose,
    /// The cloud in `frame`.
    local: Vec<Vec3>,
    /// An unknown mug's completed model, in `frame`.
    completed: Option<MugModel>,
    label: String,
    /// The grounded hook's index, `None` for any hook.
    hook: Option<usize>,
}

fn check_pose(what: Field, p: &Pose) -> Result<(), PlanError> {
    if !(p.translation.is_finite() && p.rotation.is_finite()) {
        return Err(PlanError::NonFinite(what));
    }
    if (p.rotation.length() - 1.0).abs() > limits::UNIT_QUATERNION_TOL {
        return Err(PlanError::NotUnit(what));
    }
    Ok(())
}

impl Pipeline {
    pub fn load(config: PipelineConfig, device: &Device) -> Result<Pipeline, LoadError> {
        let assets = AssetLibrary::load(&config.assets)?;
        Pipeline::with_assets(config, assets, device)
    }

    /// [`Pipeline::load`] over assets the caller has loaded already (from
    /// `config.assets`), so that a caller that checks ids first reads them once.
    pub fn with_assets(
        config: PipelineConfig,
        assets: AssetLibrary,
        device: &Device,
    ) -> Result<Pipeline, LoadError> {
        // The weights first: a missing model folder is named as such, not
        // as the missing table inside it.
        let (mut trained, net) = model::load(&config.weights, device)?;
        let table_path = config.weights.join(model::LANGUAGE_FILE);
        let table = EmbeddingTable::load(&table_path)?;
        if let Some(steps) = config.steps {
            if steps == 0 || steps > trained.scheduler.train_steps {
                return Err(LoadError::Config(format!(
                    "diffusion steps {steps} outside 1..={} (the trained T)",
                    trained.scheduler.train_steps
                )));
            }
            trained.scheduler.inference_steps = steps;
        }
        if trained.language_encoder != table.encoder {
            return Err(LoadError::Config(format!(
                "weights were trained on `{}` embeddings, the table is `{}`",
                trained.language_encoder, table.encoder
            )));
        }
        let mut served_racks: Vec<Rack> = if config.racks.is_empty() {
            assets.racks.clone()
        } else {
            config
                .racks
                .iter()
                .map(|id| match assets.rack(id) {
                    Ok(r) => Ok(r.clone()),
                    Err(_) => assets.load_family_rack(id),
                })
                .collect::<Result<Vec<_>, _>>()?
        };
        for path in &config.rack_files {
            served_racks.push(Rack::load(path)?);
        }
        let mut ids: Vec<String> = Vec::with_capacity(served_racks.len());
        for r in &served_racks {
            if ids.contains(&r.meta.id) {
                return Err(LoadError::Config(format!(
                    "rack id `{}` is served twice (a rack file must not reuse an id of the assets or of another file)",
                    r.meta.id
                )));
            }
            ids.push(r.meta.id.clone());
        }
        match trained.conditioning {
            // Every label grounding can return must have its embedding, so
            // that no request can meet a missing one (checked once, here).
            Conditioning::Sentence => {
                for r in &served_racks {
                    for label in r
                        .hooks
                        .iter()
                        .map(|h| h.label.as_str())
                        .chain([crate::language::ARBITRARY])
                    {
                        if table.get(label).is_none() {
                            return Err(LoadError::Config(format!(
                                "rack `{}`: the model {} is conditioned on its training racks' hook labels, and its instruction table {} has no embedding for `{label}`; serve this rack with a rack-general model (assets/weights/lhgd_racks)",
                                r.meta.id,
                                config.weights.display(),
                                table_path.display()
                            )));
                        }
                    }
                }
            }
            Conditioning::Hook => {
                if let Some(r) = served_racks.iter().find(|r| r.hooks.is_empty()) {
                    return Err(LoadError::Config(format!("rack `{}` has no hooks", r.meta.id)));
                }
            }
        }
        let rack_refs: Vec<&Rack> = served_racks.iter().collect();
        let sampler = Sampler::new(trained, net, &rack_refs, device)?;
        let served: Vec<Served> = served_racks
            .into_iter()
            .map(|rack| Served {
                facts: RackFacts::of(&rack),
                frames: rack.hooks.iter().map(hook_frame).collect(),
                descriptors: rack.hooks.iter().map(hook_descriptor).collect(),
                rack,
            })
            .collect();
        let racks = ids;
        // `"*"` anywhere: every mug of the library, built on first use.
        let lazy = config.known_mugs.iter().any(|m| m == "*");
        let known_ids: Vec<String> = if lazy {
            assets.mugs.iter().map(|m| m.meta.id.clone()).collect()
        } else {
            config.known_mugs.clone()
        };
        let mut known = HashMap::new();
        for id in known_ids {
            let m = assets.mug(&id)?;
            let cell = OnceLock::new();
            if !lazy {
                let _ = cell.set(MugModel::known(m));
            }
            known.insert(id, cell);
        }
        Ok(Pipeline {
            config,
            assets,
            table,
            sampler,
            served,
            racks,
            known,
        })
    }

    /// Serve one more mug as known (e.g. one brought in by
    /// [`crate::scene::import`] after load): its GDC model is built on the
    /// first request that names it. Refused when the id is taken.
    pub fn add_known_mug(&mut self, mug: crate::scene::Mug) -> Result<(), LoadError> {
        let id = mug.meta.id.clone();
        if self.assets.mug(&id).is_ok() {
            return Err(LoadError::Config(format!(
                "mug id `{id}` is already in the library"
            )));
        }
        self.assets.mugs.push(mug);
        self.known.insert(id, OnceLock::new());
        Ok(())
    }

    /// Served rack ids.
    pub fn racks(&self) -> &[String] {
        &self.racks
    }

    /// What is served for rack `id`.
    fn served(&self, id: &str) -> Option<&Served> {
        self.served.iter().find(|s| s.rack.meta.id == id)
    }

    /// A served rack by id.
    pub fn served_rack(&self, id: &str) -> Option<&Rack> {
        self.served(id).map(|s| &s.rack)
    }

    /// The instructions valid for a served rack.
    pub fn valid_instructions(&self, id: &str) -> Option<Vec<String>> {
        self.served(id).map(|s| s.facts.valid())
    }

    fn validate(&self, q: &GoalQuery) -> Result<Valid, PlanError> {
        if q.k == 0 || q.k > self.config.max_k {
            return Err(PlanError::BadK {
                k: q.k,
                max: self.config.max_k,
            });
        }
        let n = q.cloud.len();
        if n > self.config.max_points {
            return Err(PlanError::TooLarge {
                what: Quantity::CloudPoints,
                found: n,
                max: self.config.max_points,
            });
        }
        if n < limits::MIN_POINTS {
            return Err(PlanError::TooFewPoints {
                found: n,
                min: limits::MIN_POINTS,
            });
        }
        if let Some(i) = q.cloud.iter().position(|p| !p.is_finite()) {
            return Err(PlanError::NonFinite(Field::CloudPoint(i)));
        }
        check_pose(Field::RackPose, &q.rack_pose)?;
        if let Some(p) = &q.mug_pose {
            check_pose(Field::MugPose, p)?;
        }
        // The wire's workspace bound, for in-process callers too: beyond it
        // the network's numbers overflow.
        lhgd_shared::wire::check_workspace(
            q.cloud.iter().map(|p| p.to_array()),
            &pose_to_array(&q.rack_pose),
            q.mug_pose.map(|p| pose_to_array(&p)).as_ref(),
        )
        .map_err(PlanError::OutOfWorkspace)?;
        let rack = self
            .racks
            .iter()
            .position(|r| *r == q.rack)
            .ok_or_else(|| PlanError::UnknownRack {
                id: q.rack.clone(),
                valid: self.racks.clone(),
            })?;
        if let Some(id) = &q.known_mug
            && !self.known.contains_key(id)
        {
            let mut valid: Vec<String> = self.known.keys().cloned().collect();
            valid.sort();
            return Err(PlanError::UnknownMug {
                id: id.clone(),
                valid,
            });
        }
        let facts = &self.served[rack].facts;
        let g = match &q.instruction {
            Instruction::Text(s) => {
                if s.len() > limits::MAX_INSTRUCTION_BYTES {
                    return Err(PlanError::TooLarge {
                        what: Quantity::InstructionBytes,
                        found: s.len(),
                        max: limits::MAX_INSTRUCTION_BYTES,
                    });
                }
                ground(s, facts)?
            }
            Instruction::Embedding(v) => self.table.ground_embedding(v, facts)?,
        };
        // The mug's current pose: given, or estimated from the cloud (DESIGN §3).
        let mug_pose = match q.mug_pose {
            Some(p) => p,
            // A given pose was checked above; an estimated one is checked here.
            None => {
                let p = crate::estimate::estimate_mug_pose(&q.cloud)?;
                check_pose(Field::EstimatedMugPose, &p)?;
                p
            }
        };
        let inv = inverse(&mug_pose);
        let local: Vec<Vec3> = q.cloud.iter().map(|&p| inv.transform_point(p)).collect();
        // An unknown mug is completed before the network: the completion's
        // frame (the body axis refitted to the wall) is a better mug frame
        // than one given or estimated off the axis, and the network, trained
        // on exact frames, reads the cloud in it. Goals are reported in the
        // query's frame again (`finish`), so ΔT is what it would be.
        if q.known_mug.is_some() {
            return Ok(Valid {
                rack,
                mug_pose,
                frame: Pose::IDENTITY,
                local,
                completed: None,
                label: g.label,
                hook: g.hook,
            });
        }
        // A panic here is a bug; it answers this query `Internal` and no other.
        let (frame, completed) = catch_unwind(AssertUnwindSafe(|| {
            MugModel::completed_in_own_frame(&local, &self.config.gdc)
        }))
        .map_err(|panic| {
            PlanError::Internal(format!(
                "panic in this request's mug completion: {}",
                panic_message(panic.as_ref())
            ))
        })?
        .ok_or(Unplannable::TooSparse {
            points: local.len(),
            min_neighbours: crate::completion::MIN_NEIGHBOURS,
            radius_mm: crate::completion::NEIGHBOUR_RADIUS * 1e3,
        })?;
        let local = if frame == Pose::IDENTITY {
            local
        } else {
            local.iter().map(|&p| frame.inverse_transform_point(p)).collect()
        };
        Ok(Valid {
            rack,
            mug_pose,
            frame,
            local,
            completed: Some(completed),
            label: g.label,
            hook: g.hook,
        })
    }

    /// Plan every query; one answer (or error) per query, in order.
    ///
    /// Isolation: a query's answer depends on that query alone. Each query
    /// is checked after every stage — validation, encoding (finite context
    /// tokens), diffusion (finite rows), GDC (no panic, finite poses) — and
    /// its deadline before the diffusion, after it and between GDC
    /// iterations; a query that fails is answered alone, and its batch mates
    /// get bit for bit the answer they would get planned alone.
    pub fn plan(&self, queries: &[GoalQuery]) -> Vec<Result<GoalAnswer, PlanError>> {
        let t0 = Instant::now();
        let n = queries.len();
        let mut results: Vec<Option<Result<GoalAnswer, PlanError>>> = vec![None; n];
        // Each per-query stage runs over the batch's queries in parallel (the
        // daemon's batches): one query's mug completion, encoders or GDC tail
        // no longer leaves the other core idle while its batch mates wait.
        // Every stage of a query reads that query alone, so its answer is the
        // same bits in any batch and on any thread (tests/tests/isolation.rs).
        let checked: Vec<Option<Valid>> = queries
            .par_iter()
            .map(|q| self.validate(q))
            .collect::<Vec<_>>()
            .into_iter()
            .zip(&mut results)
            .map(|(v, r)| v.map_err(|e| *r = Some(Err(e))).ok())
            .collect();
        let validate_us = t0.elapsed().as_micros() as u64;
        let t1 = Instant::now();
        let encoded: Vec<Option<Result<Encoded, PlanError>>> = queries
            .par_iter()
            .zip(&checked)
            .map(|(q, v)| {
                let v = v.as_ref()?;
                Some(if expired(q) {
                    Err(PlanError::DeadlineExceeded(Stage::BeforeDiffusion))
                } else {
                    self.prepare(q, v)
                })
            })
            .collect();
        let mut prepared = Vec::new();
        // Per query: its parts in `prepared` (one, or one per hook for "any
        // hook" with a rack-general model) and the hook of each part.
        let mut slot: Vec<Option<QueryParts>> = vec![None; n];
        for (i, e) in encoded.into_iter().enumerate() {
            match e {
                None => {}
                Some(Ok(parts)) => {
                    slot[i] = Some(
                        parts
                            .into_iter()
                            .map(|(p, hook)| {
                                prepared.push(p);
                                (prepared.len() - 1, hook)
                            })
                            .collect(),
                    );
                }
                Some(Err(e)) => results[i] = Some(Err(e)),
            }
        }
        let encode_us = t1.elapsed().as_micros() as u64;
        let t2 = Instant::now();
        let mut sampled: Vec<Option<Result<Vec<Pose>, ModelError>>> = match self.sampler.sample(&prepared) {
            Ok(s) => s.into_iter().map(Some).collect(),
            // A failure of the shared batch (a bug): sample each query alone,
            // so that it stays the failing query's own.
            Err(e) if prepared.len() <= 1 => vec![Some(Err(e))],
            Err(_) => prepared
                .iter()
                .map(|p| {
                    Some(
                        self.sampler
                            .sample(std::slice::from_ref(p))
                            .and_then(|mut v| v.pop().unwrap_or(Ok(Vec::new()))),
                    )
                })
                .collect(),
        };
        let diffusion_us = t2.elapsed().as_micros() as u64;
        // Each query's sampled poses (in the rack frame), or why it has none.
        let mut to_finish: Vec<(usize, Vec<Pose>)> = Vec::new();
        for (i, q) in queries.iter().enumerate() {
            let (Some(parts), Some(v)) = (&slot[i], &checked[i]) else {
                continue;
            };
            let mut poses = Vec::with_capacity(q.k);
            let mut failed = None;
            for &(s, hook) in parts {
                match sampled[s].take() {
                    // A rack-general model answers in the hook's frame.
                    Some(Ok(p)) => match hook {
                        Some(h) => {
                            let f = self.served[v.rack].frames[h];
                            poses.extend(p.iter().map(|p| compose(&f, p)));
                        }
                        None => poses.extend(p),
                    },
                    Some(Err(e)) => {
                        failed.get_or_insert(model_error(e));
                    }
                    None => {
                        failed.get_or_insert(PlanError::Internal(
                            "a part of this query was not sampled".into(),
                        ));
                    }
                }
            }
            match failed {
                Some(e) => results[i] = Some(Err(e)),
                None => to_finish.push((i, poses)),
            }
        }
        let finished: Vec<(usize, Result<GoalAnswer, PlanError>)> = to_finish
            .into_par_iter()
            .map(|(i, poses)| {
                let (q, v) = (
                    &queries[i],
                    checked[i].as_ref().expect("a sampled query was validated"),
                );
                if expired(q) {
                    return (i, Err(PlanError::DeadlineExceeded(Stage::AfterDiffusion)));
                }
                let t3 = Instant::now();
                // A panic here is a bug; it answers this query `Internal` and no other.
                let answer = catch_unwind(AssertUnwindSafe(|| self.finish(q, v, &poses)))
                    .unwrap_or_else(|panic| {
                        Err(PlanError::Internal(format!(
                            "panic in this request's GDC: {}",
                            panic_message(panic.as_ref())
                        )))
                    })
                    .map(|mut a| {
                        a.timings = Timings {
                            validate_us,
                            encode_us,
                            diffusion_us,
                            gdc_us: t3.elapsed().as_micros() as u64,
                            total_us: t0.elapsed().as_micros() as u64,
                        };
                        a
                    });
                (i, answer)
            })
            .collect();
        for (i, answer) in finished {
            results[i] = Some(answer);
        }
        results
            .into_iter()
            .map(|r| r.unwrap_or_else(|| Err(PlanError::Internal("no answer was produced".into()))))
            .collect()
    }

    /// Encode one validated query for the shared diffusion: one part, or —
    /// "any hook" with a rack-general model — one part per hook of the rack,
    /// the K candidates dealt out in turn from hook `seed mod H`, each keeping
    /// the RNG stream it has as a candidate of the whole query.
    fn prepare(&self, q: &GoalQuery, v: &Valid) -> Result<Encoded, PlanError> {
        let served = &self.served[v.rack];
        match self.sampler.config.conditioning {
            Conditioning::Sentence => {
                // Grounding only returns labels of the rack's hooks, and load
                // checks that each has an embedding; a miss is a bug of this query.
                let emb = self.table.get(&v.label).ok_or_else(|| {
                    PlanError::Internal(format!("grounded label `{}` has no embedding", v.label))
                })?;
                let key = Sampler::rack_key(&q.rack, None);
                let p = self
                    .sampler
                    .prepare(&v.local, &key, emb, q.k, q.seed)
                    .map_err(model_error)?;
                Ok(vec![(p, None)])
            }
            Conditioning::Hook => {
                let hooks: Vec<usize> = match v.hook {
                    Some(h) => vec![h],
                    None => (0..served.rack.hooks.len()).collect(),
                };
                let first = (q.seed % hooks.len() as u64) as usize;
                let mut parts = Vec::with_capacity(hooks.len());
                let mut stream = 0u64;
                for j in 0..hooks.len() {
                    let h = hooks[(first + j) % hooks.len()];
                    let k = q.k / hooks.len() + usize::from(j < q.k % hooks.len());
                    if k == 0 {
                        continue;
                    }
                    let key = Sampler::rack_key(&q.rack, Some(h));
                    let descriptor = &served.descriptors[h];
                    let mut p = self
                        .sampler
                        .prepare(&v.local, &key, descriptor, k, q.seed)
                        .map_err(model_error)?;
                    p.first_stream = stream;
                    stream += k as u64;
                    parts.push((p, Some(h)));
                }
                Ok(parts)
            }
        }
    }

    fn finish(&self, q: &GoalQuery, v: &Valid, poses: &[Pose]) -> Result<GoalAnswer, PlanError> {
        if self.config.inject_gdc_panic_seed == Some(q.seed) {
            panic!("injected fault: GDC of the request with seed {}", q.seed);
        }
        let rack = &self.served[v.rack].rack;
        let known = q.known_mug.as_ref().and_then(|id| {
            let cell = self.known.get(id)?;
            let mug = self.assets.mug(id).ok()?;
            Some(cell.get_or_init(|| MugModel::known(mug)))
        });
        let model = known.or(v.completed.as_ref()).ok_or_else(|| {
            PlanError::Internal("a validated query has neither a known nor a completed mug".into())
        })?;
        let down = q.rack_pose.rotation.inverse() * -Vec3::Z;
        let scored: Vec<Scored> = if q.skip_gdc {
            score_only(model, poses, rack, down, &self.config.gdc)
        } else {
            correct_and_rank(model, poses, rack, down, &self.config.gdc, q.seed, q.deadline).map_err(|e| {
                match e {
                    GdcError::DeadlineExceeded => PlanError::DeadlineExceeded(Stage::Gdc),
                    GdcError::Schedule(e) => PlanError::Internal(e.to_string()),
                }
            })?
        };
        let to_mug = inverse(&v.mug_pose);
        // The handle's location in the mug frame decides which hook a pose uses.
        let handle = self.handle_point(q, &v.local);
        let mut candidates = Vec::with_capacity(scored.len());
        // The candidates are poses of `frame`; the answer's goal is that of
        // the mug frame the query gave (or was estimated), as WIRE.md says.
        let from_frame = (v.frame != Pose::IDENTITY).then(|| inverse(&v.frame));
        for s in &scored {
            let goal = compose(&q.rack_pose, &s.pose);
            let goal = from_frame.map_or(goal, |f| compose(&goal, &f));
            let delta = compose(&goal, &to_mug);
            let finite = |p: &Pose| p.translation.is_finite() && p.rotation.is_finite();
            if !(finite(&goal) && finite(&delta) && s.c_gdc.is_finite()) {
                return Err(Unplannable::NonFiniteGoal.into());
            }
            let at = s.pose.transform_point(handle);
            let hook = rack
                .hooks
                .iter()
                .enumerate()
                .map(|(i, h)| {
                    (
                        i,
                        h.centreline
                            .iter()
                            .map(|c| c.distance(at))
                            .fold(Real::INFINITY, Real::min),
                    )
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map_or(0, |(i, _)| i);
            candidates.push(Candidate {
                goal,
                delta,
                c_gdc: s.c_gdc,
                overlap: s.overlap,
                iterations: s.iterations,
                hook,
            });
        }
        let handle_seen = match model {
            MugModel::Known { .. } => true,
            MugModel::Completed { mug, .. } => mug.handle_seen(),
        };
        Ok(GoalAnswer {
            candidates,
            hook: v.hook.map(|h| rack.hooks[h].label.clone()),
            handle_seen,
            timings: Timings::default(),
        })
    }

    /// A point of the handle (mug frame): the known mug's opening centre, else
    /// the cloud's farthest extent toward +x (the handle side by convention).
    fn handle_point(&self, q: &GoalQuery, local: &[Vec3]) -> Vec3 {
        if let Some(c) = q
            .known_mug
            .as_ref()
            .and_then(|id| self.assets.mug(id).ok())
            .and_then(|m| m.opening_centre())
        {
            return c;
        }
        local
            .iter()
            .copied()
            .fold(Vec3::ZERO, |a, p| if p.x > a.x { p } else { a })
    }
}

/// Whether the query's deadline has passed.
fn expired(q: &GoalQuery) -> bool {
    q.deadline.is_some_and(|d| Instant::now() >= d)
}

/// The text of a caught panic.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

fn model_error(e: ModelError) -> PlanError {
    match e {
        ModelError::NonFiniteOutput { .. } | ModelError::Diffusion(DiffusionError::NonFinite { .. }) => {
            Unplannable::NonFiniteNetworkOutput(e.to_string()).into()
        }
        ModelError::TooFewPoints { found, min } => PlanError::TooFewPoints { found, min },
        ModelError::NonFinite(i) => PlanError::NonFinite(Field::CloudPoint(i)),
        ModelError::EmbeddingSize { found, expected } => PlanError::Language(LanguageError::BadEmbedding(
            format!("{found} values, expected {expected}"),
        )),
        other => PlanError::Internal(other.to_string()),
    }
}
