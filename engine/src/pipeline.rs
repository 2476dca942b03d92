//! The one code path from requests to ranked goal poses (DESIGN §3, §9): the
//! daemon, the in-process benchmarks and evaluation all call [`Pipeline::plan`].
//!
//! validate → observed cloud into the mug frame (the request's mug pose, or one
//! estimated from the cloud, `estimate`) →
//! instruction grounding → one batched reverse diffusion over all candidates
//! of all queries → GDC correction and C_GDC per candidate (parallel) → rank →
//! goal poses and ΔT in the world frame, with per-stage timings.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use burn::prelude::Device;
use lhgd_shared::{Status, limits};

use crate::gdc::{GdcParams, MugModel, Scored, correct_and_rank, score_only};
use crate::geometry::{Pose, Real, Vec3, compose, inverse};
use crate::language::{EmbeddingTable, LanguageError, ground};
use crate::model::{self, ModelError, Sampler};
use crate::scene::{AssetLibrary, SceneError};

/// What the pipeline is built from (the daemon maps its TOML onto this).
#[derive(Debug, Clone)]
pub struct PipelineConfig {
    pub assets: PathBuf,
    pub weights: PathBuf,
    /// Racks served; empty = all in the assets.
    pub racks: Vec<String>,
    /// Mugs a query may name as known; `["*"]` = all.
    pub known_mugs: Vec<String>,
    /// Reverse-diffusion steps (≤ the trained T); `None` = as trained.
    pub steps: Option<usize>,
    pub gdc: GdcParams,
    /// Dilation radius of an unknown mug's cloud (m).
    pub shell_radius: Real,
    pub max_k: usize,
    pub max_points: usize,
}

impl PipelineConfig {
    /// All racks, all mugs known, steps as trained, default GDC, 3 mm shell,
    /// the wire limits — what the CLI tools and benches use.
    pub fn defaults(assets: PathBuf, weights: PathBuf) -> PipelineConfig {
        PipelineConfig {
            assets,
            weights,
            racks: vec![],
            known_mugs: vec!["*".into()],
            steps: None,
            gdc: GdcParams::default(),
            shell_radius: 0.003,
            max_k: limits::MAX_K,
            max_points: limits::MAX_POINTS,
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

/// Microseconds per stage.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timings {
    pub validate_us: u64,
    pub encode_us: u64,
    /// The batched diffusion, shared by all queries of the call.
    pub diffusion_us: u64,
    pub gdc_us: u64,
    pub total_us: u64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GoalAnswer {
    pub candidates: Vec<Candidate>,
    /// The grounded hook, `None` for "any hook".
    pub hook: Option<String>,
    pub timings: Timings,
}

/// Why a query got no answer; each maps to a wire [`Status`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("{0}")]
    TooLarge(String),
    #[error("mug cloud has {found} points, at least {min} are needed")]
    TooFewPoints { found: usize, min: usize },
    #[error("{0} is not finite")]
    NonFinite(String),
    #[error("{0} quaternion is not unit length")]
    NotUnit(&'static str),
    #[error("unknown rack `{id}`; served racks: {}", valid.join(", "))]
    UnknownRack { id: String, valid: Vec<String> },
    #[error("unknown mug `{id}`; known mugs: {}", valid.join(", "))]
    UnknownMug { id: String, valid: Vec<String> },
    #[error(transparent)]
    Language(#[from] LanguageError),
    #[error("{0}")]
    BadParameter(String),
    #[error("internal error: {0}")]
    Internal(String),
}

impl PlanError {
    pub fn status(&self) -> Status {
        match self {
            PlanError::TooLarge(_) => Status::TooLarge,
            PlanError::TooFewPoints { .. } => Status::TooFewPoints,
            PlanError::NonFinite(_) => Status::NonFinite,
            PlanError::NotUnit(_) => Status::NotUnitQuaternion,
            PlanError::UnknownRack { .. } => Status::UnknownRack,
            PlanError::UnknownMug { .. } => Status::UnknownMug,
            PlanError::Language(LanguageError::Ungrounded { .. }) => Status::UngroundedInstruction,
            PlanError::Language(LanguageError::HookNotOnRack { .. }) => Status::HookNotOnRack,
            PlanError::Language(LanguageError::BadEmbedding(_)) => Status::BadEmbedding,
            PlanError::BadParameter(_) => Status::BadParameter,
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
    racks: Vec<String>,
    known: HashMap<String, MugModel>,
}

/// A query that passed validation, with its mug-frame cloud and grounding.
struct Valid {
    rack: usize,
    mug_pose: Pose,
    local: Vec<Vec3>,
    label: String,
    hook: Option<String>,
}

fn check_pose(what: &'static str, p: &Pose) -> Result<(), PlanError> {
    if !(p.translation.is_finite() && p.rotation.is_finite()) {
        return Err(PlanError::NonFinite(what.into()));
    }
    if (p.rotation.length() - 1.0).abs() > 1e-3 {
        return Err(PlanError::NotUnit(what));
    }
    Ok(())
}

impl Pipeline {
    pub fn load(config: PipelineConfig, device: &Device) -> Result<Pipeline, LoadError> {
        let assets = AssetLibrary::load(&config.assets)?;
        let table = EmbeddingTable::load(&config.assets.join("weights/language.json"))?;
        let (mut trained, net) = model::load(&config.weights, device)?;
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
        let racks: Vec<String> = if config.racks.is_empty() {
            assets.racks.iter().map(|r| r.meta.id.clone()).collect()
        } else {
            config.racks.clone()
        };
        let rack_refs = racks
            .iter()
            .map(|id| assets.rack(id))
            .collect::<Result<Vec<_>, _>>()?;
        let sampler = Sampler::new(trained, net, &rack_refs, device)?;
        let known_ids: Vec<String> = if config.known_mugs == ["*"] {
            assets.mugs.iter().map(|m| m.meta.id.clone()).collect()
        } else {
            config.known_mugs.clone()
        };
        let mut known = HashMap::new();
        for id in known_ids {
            let m = assets.mug(&id)?;
            known.insert(id, MugModel::known(m));
        }
        Ok(Pipeline {
            config,
            assets,
            table,
            sampler,
            racks,
            known,
        })
    }

    /// Served rack ids.
    pub fn racks(&self) -> &[String] {
        &self.racks
    }

    fn validate(&self, q: &GoalQuery) -> Result<Valid, PlanError> {
        if q.k == 0 || q.k > self.config.max_k {
            return Err(PlanError::BadParameter(format!(
                "k = {}, must be in 1..={}",
                q.k, self.config.max_k
            )));
        }
        let n = q.cloud.len();
        if n > self.config.max_points {
            return Err(PlanError::TooLarge(format!(
                "{n} points, at most {}",
                self.config.max_points
            )));
        }
        if n < limits::MIN_POINTS {
            return Err(PlanError::TooFewPoints {
                found: n,
                min: limits::MIN_POINTS,
            });
        }
        if let Some(i) = q.cloud.iter().position(|p| !p.is_finite()) {
            return Err(PlanError::NonFinite(format!("cloud point {i}")));
        }
        check_pose("rack_pose", &q.rack_pose)?;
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
        let rack_asset = self
            .assets
            .rack(&self.racks[rack])
            .map_err(|e| PlanError::Internal(e.to_string()))?;
        let hooks: Vec<&str> = rack_asset.hooks.iter().map(|h| h.label.as_str()).collect();
        let g = match &q.instruction {
            Instruction::Text(s) => {
                if s.len() > limits::MAX_INSTRUCTION_BYTES {
                    return Err(PlanError::TooLarge(format!("instruction of {} bytes", s.len())));
                }
                ground(s, &hooks)?
            }
            Instruction::Embedding(v) => self.table.ground_embedding(v, &hooks)?,
        };
        // The mug's current pose: given, or estimated from the cloud (DESIGN §3).
        let mug_pose = match q.mug_pose {
            Some(p) => p,
            None => crate::estimate::estimate_mug_pose(&q.cloud).map_err(|e| {
                PlanError::BadParameter(format!("no mug pose given and none could be estimated: {e}"))
            })?,
        };
        check_pose("mug_pose", &mug_pose)?;
        let inv = inverse(&mug_pose);
        Ok(Valid {
            rack,
            mug_pose,
            local: q.cloud.iter().map(|&p| inv.transform_point(p)).collect(),
            label: g.label,
            hook: g.hook,
        })
    }

    /// Plan every query; one answer (or error) per query, in order.
    pub fn plan(&self, queries: &[GoalQuery]) -> Vec<Result<GoalAnswer, PlanError>> {
        let t0 = Instant::now();
        let checked: Vec<Result<Valid, PlanError>> = queries.iter().map(|q| self.validate(q)).collect();
        let validate_us = t0.elapsed().as_micros() as u64;
        // Encode the valid ones.
        let t1 = Instant::now();
        let mut prepared = Vec::new();
        let mut slot: Vec<Option<usize>> = Vec::with_capacity(queries.len());
        let mut results: Vec<Option<Result<GoalAnswer, PlanError>>> = vec![None; queries.len()];
        for (i, (q, c)) in queries.iter().zip(&checked).enumerate() {
            match c {
                Ok(v) => {
                    let emb = self
                        .table
                        .get(&v.label)
                        .expect("grounded labels are in the table");
                    match self.sampler.prepare(&v.local, &q.rack, emb, q.k, q.seed) {
                        Ok(p) => {
                            slot.push(Some(prepared.len()));
                            prepared.push(p);
                        }
                        Err(e) => {
                            slot.push(None);
                            results[i] = Some(Err(model_error(e)));
                        }
                    }
                }
                Err(e) => {
                    slot.push(None);
                    results[i] = Some(Err(e.clone()));
                }
            }
        }
        let encode_us = t1.elapsed().as_micros() as u64;
        let t2 = Instant::now();
        let sampled = match self.sampler.sample(&prepared) {
            Ok(s) => s,
            Err(e) => {
                let err = model_error(e);
                return results
                    .into_iter()
                    .map(|r| r.unwrap_or_else(|| Err(err.clone())))
                    .collect();
            }
        };
        let diffusion_us = t2.elapsed().as_micros() as u64;
        for (i, q) in queries.iter().enumerate() {
            let (Some(s), Ok(v)) = (slot[i], &checked[i]) else {
                continue;
            };
            let t3 = Instant::now();
            let answer = self.finish(q, v, &sampled[s]).map(|mut a| {
                a.timings = Timings {
                    validate_us,
                    encode_us,
                    diffusion_us,
                    gdc_us: t3.elapsed().as_micros() as u64,
                    total_us: t0.elapsed().as_micros() as u64,
                };
                a
            });
            results[i] = Some(answer);
        }
        results
            .into_iter()
            .map(|r| r.expect("every query answered"))
            .collect()
    }

    fn finish(&self, q: &GoalQuery, v: &Valid, poses: &[Pose]) -> Result<GoalAnswer, PlanError> {
        let rack = self
            .assets
            .rack(&self.racks[v.rack])
            .map_err(|e| PlanError::Internal(e.to_string()))?;
        let shell;
        let model = match q.known_mug.as_ref().and_then(|id| self.known.get(id)) {
            Some(m) => m,
            None => {
                shell = MugModel::shell(v.local.clone(), self.config.shell_radius);
                &shell
            }
        };
        let down = q.rack_pose.rotation.inverse() * -Vec3::Z;
        let scored: Vec<Scored> = if q.skip_gdc {
            score_only(model, poses, rack, down, &self.config.gdc)
        } else {
            correct_and_rank(model, poses, rack, down, &self.config.gdc, q.seed)
                .map_err(|e| PlanError::Internal(e.to_string()))?
        };
        let to_mug = inverse(&v.mug_pose);
        // The handle's location in the mug frame decides which hook a pose uses.
        let handle = self.handle_point(q, &v.local);
        let candidates = scored
            .iter()
            .map(|s| {
                let goal = compose(&q.rack_pose, &s.pose);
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
                Candidate {
                    goal,
                    delta: compose(&goal, &to_mug),
                    c_gdc: s.c_gdc,
                    overlap: s.overlap,
                    iterations: s.iterations,
                    hook,
                }
            })
            .collect();
        Ok(GoalAnswer {
            candidates,
            hook: v.hook.clone(),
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

fn model_error(e: ModelError) -> PlanError {
    match e {
        ModelError::TooFewPoints { found, min } => PlanError::TooFewPoints { found, min },
        ModelError::NonFinite(i) => PlanError::NonFinite(format!("cloud point {i}")),
        ModelError::EmbeddingSize { found, expected } => PlanError::Language(LanguageError::BadEmbedding(
            format!("{found} values, expected {expected}"),
        )),
        other => PlanError::Internal(other.to_string()),
    }
}
