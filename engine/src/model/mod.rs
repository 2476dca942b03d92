//! The LHGD network and its weights (DESIGN §5).
//!
//! - [`net`]: the burn modules (PointNets, encoders, Agent Attention, head).
//! - [`infer`]: the same network's diffusion step folded for inference
//!   (constants hoisted, linear maps re-associated), on [`kernel`]'s dense layers.
//! - [`kernel`]: row-independent dense layers with the SIMD path picked at run time.
//! - [`sampler`]: batched reverse diffusion over many requests, with the
//!   per-request tokens computed once and rack tokens cached at load.
//!
//! A weights folder holds `config.json` ([`TrainedConfig`]: network sizes,
//! schedule, translation normalisation, encoder) and `model.bpk` (burnpack record).
//! The backend is the burn `Device` passed in; the default is burn-flex on CPU.

pub mod hook_frame;
pub mod infer;
pub mod kernel;
pub mod net;
pub mod sampler;

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use serde::{Deserialize, Serialize};

use crate::geometry::{Mat3, Pose, Real, Vec3};
use crate::schedule::SchedulerConfig;
pub use net::{Denoiser, DenoiserConfig};
pub use sampler::{Prepared, Sampler};

/// Diffusion (the paper) or the one-shot regression baseline (TAX-Pose-like).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    Diffusion,
    Regression,
}

/// What the network is told about the hook, and in which frame it works.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Conditioning {
    /// The paper: a sentence embedding of the hook's label (or "arbitrary");
    /// goal and rack cloud in the rack frame. Serves the racks it was trained on.
    #[default]
    Sentence,
    /// Rack-general ([`hook_frame`]): the grounded hook's descriptor; goal and
    /// rack cloud in that hook's frame. "Any hook" spreads the candidates over
    /// the rack's hooks. Serves racks it has never seen.
    Hook,
}

impl Conditioning {
    pub fn is_sentence(&self) -> bool {
        *self == Conditioning::Sentence
    }
}

/// Everything needed to rebuild and use a trained network (`config.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainedConfig {
    pub kind: ModelKind,
    /// Absent in the paper's models (sentence conditioning, rack frame).
    #[serde(default, skip_serializing_if = "Conditioning::is_sentence")]
    pub conditioning: Conditioning,
    pub net: DenoiserConfig,
    pub scheduler: SchedulerConfig,
    /// Goal translations (rack frame, or hook frame for [`Conditioning::Hook`]) are normalised as (x − mean)/std per axis.
    pub translation_mean: [Real; 3],
    pub translation_std: [Real; 3],
    /// Sentence encoder of the conditioning table (requests' own embeddings must match).
    pub language_encoder: String,
    /// Seed of the rack clouds (sampled from the rack meshes at load, as in training).
    pub rack_cloud_seed: u64,
    /// Free-form provenance: dataset, epochs, losses.
    #[serde(default)]
    pub notes: serde_json::Value,
}

/// File names inside a weights folder.
pub const CONFIG_FILE: &str = "config.json";
pub const RECORD_FILE: &str = "model.bpk";
/// The instruction-embedding table a model was trained with, stored beside its
/// weights: the sentence encoder is part of the model, so a model folder is
/// complete on its own (`lhgd train` copies the table into it).
pub const LANGUAGE_FILE: &str = "language.json";

/// Why weights cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(
        "{path}: weights folder not found; train with `lhgd train` or point `weights` at assets/weights/lhgd"
    )]
    MissingWeights { path: PathBuf },
    #[error("{path}: {message}")]
    BadConfig { path: PathBuf, message: String },
    #[error(
        "{path}: record does not match config.json ({message}); the two files come from different trainings"
    )]
    Mismatch { path: PathBuf, message: String },
    #[error("unknown rack `{0}` (no cached embedding)")]
    UnknownRack(String),
    #[error("mug cloud has {found} points; at least {min} are needed")]
    TooFewPoints { found: usize, min: usize },
    #[error("mug cloud has a non-finite point at index {0}")]
    NonFinite(usize),
    #[error("instruction embedding has {found} values, the model takes {expected}")]
    EmbeddingSize { found: usize, expected: usize },
    #[error(transparent)]
    Diffusion(#[from] crate::schedule::hybrid::DiffusionError),
    /// The network's output for one request is not finite: its inputs drove
    /// the model out of range. Confined to that request.
    #[error("the model's {stage} for this request is not finite")]
    NonFiniteOutput { stage: &'static str },
}

impl TrainedConfig {
    pub fn normalise(&self, t: Vec3) -> Vec3 {
        (t - Vec3::from(self.translation_mean)) / Vec3::from(self.translation_std)
    }

    pub fn denormalise(&self, t: Vec3) -> Vec3 {
        t * Vec3::from(self.translation_std) + Vec3::from(self.translation_mean)
    }

    pub fn load(dir: &Path) -> Result<TrainedConfig, ModelError> {
        if !dir.is_dir() {
            return Err(ModelError::MissingWeights {
                path: dir.to_path_buf(),
            });
        }
        let path = dir.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| ModelError::BadConfig {
            path: path.clone(),
            message: e.to_string(),
        })?;
        serde_json::from_str(&text).map_err(|e| ModelError::BadConfig {
            path,
            message: e.to_string(),
        })
    }

    pub fn save(&self, dir: &Path) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        let mut text = serde_json::to_string_pretty(self).expect("config serialises");
        text.push('\n');
        std::fs::write(dir.join(CONFIG_FILE), text)
    }
}

/// Load `config.json` and `model.bpk` from `dir` onto `device`.
pub fn load(dir: &Path, device: &Device) -> Result<(TrainedConfig, Denoiser), ModelError> {
    let cfg = TrainedConfig::load(dir)?;
    let path = dir.join(RECORD_FILE);
    let record = ModuleRecord::load(&path).map_err(|e| ModelError::Mismatch {
        path: path.clone(),
        message: format!("{e:?}"),
    })?;
    let model = cfg
        .net
        .init(device)
        .try_load_record(record)
        .map_err(|e| ModelError::Mismatch {
            path,
            message: format!("{e:?}"),
        })?;
    Ok((cfg, model))
}

/// Save `model` and `cfg` into `dir`.
pub fn save(dir: &Path, cfg: &TrainedConfig, model: Denoiser) -> Result<(), ModelError> {
    cfg.save(dir).map_err(|e| ModelError::BadConfig {
        path: dir.join(CONFIG_FILE),
        message: e.to_string(),
    })?;
    let path = dir.join(RECORD_FILE);
    model
        .into_record()
        .save(&path)
        .map_err(|e| ModelError::BadConfig {
            path,
            message: format!("{e:?}"),
        })
}

/// Features of a pose whose translation is already normalised (the diffusion state).
pub fn state_features(p: &Pose) -> [f32; 9] {
    let m = Mat3::from_quat(p.rotation);
    let (a, b) = (m.x_axis, m.y_axis);
    let t = p.translation;
    [t.x, t.y, t.z, a.x, a.y, a.z, b.x, b.y, b.z]
}

/// Resample a cloud to exactly `n` points, deterministically for an RNG: a
/// random subset when there are more, sampling with replacement when fewer
/// (at least `min` real points are required).
pub fn resample<R: rand::Rng + ?Sized>(
    cloud: &[Vec3],
    n: usize,
    min: usize,
    rng: &mut R,
) -> Result<Vec<Vec3>, ModelError> {
    use rand::RngExt;
    if let Some(i) = cloud.iter().position(|p| !p.is_finite()) {
        return Err(ModelError::NonFinite(i));
    }
    if cloud.len() < min {
        return Err(ModelError::TooFewPoints {
            found: cloud.len(),
            min,
        });
    }
    if cloud.len() == n {
        return Ok(cloud.to_vec());
    }
    if cloud.len() > n {
        let idx = rand::seq::index::sample(rng, cloud.len(), n);
        return Ok(idx.iter().map(|i| cloud[i]).collect());
    }
    Ok((0..n).map(|_| cloud[rng.random_range(0..cloud.len())]).collect())
}

/// A `[R, N, 3]` tensor from R clouds of N points.
pub fn cloud_tensor(clouds: &[Vec<Vec3>], device: &Device) -> Tensor<3> {
    let n = clouds.first().map_or(0, Vec::len);
    let flat: Vec<f32> = clouds
        .iter()
        .flat_map(|c| c.iter().flat_map(|p| p.to_array()))
        .collect();
    Tensor::<1>::from_floats(flat.as_slice(), device).reshape([clouds.len(), n, 3])
}
