//! The daemon's TOML configuration: parsed, then checked in stages so each
//! error says which stage and which key failed (vector's `validate` style).
//!
//! Relative paths are resolved against the config file's folder, so
//! `lhgd-daemon --config configs/rack.toml` works from any directory.

use std::path::{Path, PathBuf};

use burn::prelude::Device;
use lhgd_engine::gdc::GdcParams;
use lhgd_engine::pipeline::{Pipeline, PipelineConfig};
use lhgd_engine::scene::{AssetLibrary, Mug, Rack};
use lhgd_engine::schedule::hybrid::TranslationRenoise;
use lhgd_shared::limits;
use serde::Deserialize;

/// The whole configuration file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// iceoryx2 service name.
    #[serde(default = "default_service")]
    pub service: String,
    /// Folder made by `lhgd assets`.
    pub assets: PathBuf,
    /// Folder with the trained weights (burn record + config.json).
    #[serde(default = "default_weights")]
    pub weights: PathBuf,
    /// Worker threads for diffusion and GDC (0 = all cores).
    #[serde(default)]
    pub threads: usize,
    /// Racks served: ids of the assets folder (the paper's racks or the rack
    /// family's), or paths to a rack's `.json` written by `lhgd rack import`
    /// (relative to this file), loaded at start. A rack the weights were not
    /// trained on needs a rack-general model (`assets/weights/lhgd_racks`).
    pub racks: Vec<String>,
    /// Mugs a request may name as known (their meshes serve GDC): ids of the
    /// assets folder, `"*"` for all of them, or paths to a mug's `.json`
    /// written by `lhgd mug import` (relative to this file), loaded at start.
    #[serde(default)]
    pub known_mugs: Vec<String>,
    #[serde(default)]
    pub diffusion: Diffusion,
    #[serde(default)]
    pub request: RequestLimits,
    #[serde(default)]
    pub gdc: GdcParams,
    #[serde(default)]
    pub batching: Batching,
    #[serde(default)]
    pub iceoryx2: Iceoryx2,
}

fn default_weights() -> PathBuf {
    PathBuf::from("../assets/weights/lhgd")
}

fn default_service() -> String {
    lhgd_shared::DEFAULT_SERVICE.into()
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Diffusion {
    /// Reverse-diffusion steps per request (≤ the trained T).
    pub steps: usize,
}

impl Default for Diffusion {
    fn default() -> Self {
        Diffusion { steps: 50 }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RequestLimits {
    pub default_k: usize,
    pub max_k: usize,
    pub max_points: usize,
}

impl Default for RequestLimits {
    fn default() -> Self {
        RequestLimits {
            default_k: limits::DEFAULT_K,
            max_k: limits::MAX_K,
            max_points: limits::MAX_POINTS,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Batching {
    pub max_batch: usize,
    pub max_wait_us: u64,
    pub queue_bound: usize,
}

impl Default for Batching {
    fn default() -> Self {
        Batching {
            max_batch: 8,
            max_wait_us: 500,
            queue_bound: 64,
        }
    }
}

/// iceoryx2 limits; the daemon creates the services, so it fixes them.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Iceoryx2 {
    pub max_clients: usize,
    pub max_nodes: usize,
    pub max_active_requests_per_client: usize,
}

impl Default for Iceoryx2 {
    fn default() -> Self {
        Iceoryx2 {
            max_clients: 64,
            max_nodes: 128,
            max_active_requests_per_client: 4,
        }
    }
}

/// A configuration error, attributed to its stage.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read the config: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: `{key}` {problem}")]
    Invalid {
        path: PathBuf,
        key: &'static str,
        problem: String,
    },
    #[error("{path}: loading the model: {message}")]
    Model { path: PathBuf, message: String },
    #[error("{path}: loading assets: {source}")]
    Assets {
        path: PathBuf,
        #[source]
        source: lhgd_engine::scene::SceneError,
    },
}

/// Whether a `known_mugs` (or `racks`) entry is a path to an asset's JSON rather than an id.
pub fn is_mug_path(entry: &str) -> bool {
    entry.to_ascii_lowercase().ends_with(".json")
}

/// A config that passed every stage, with its pipeline loaded. Its
/// `known_mugs` holds ids only (paths replaced by the ids they loaded).
pub struct Checked {
    pub config: Config,
    pub pipeline: Pipeline,
}

impl Config {
    /// Stage 1: read and parse; relative paths resolved against the file's folder.
    pub fn read(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut config: Config = toml::from_str(&text).map_err(|e| ConfigError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        config.assets = base.join(&config.assets);
        config.weights = base.join(&config.weights);
        for m in config.known_mugs.iter_mut().chain(config.racks.iter_mut()) {
            if is_mug_path(m) {
                *m = base.join(&*m).to_string_lossy().into_owned();
            }
        }
        Ok(config)
    }

    /// Stage 2: ranges and consistency, no I/O.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |key: &'static str, problem: String| {
            Err(ConfigError::Invalid {
                path: path.to_path_buf(),
                key,
                problem,
            })
        };
        if self.service.is_empty() || self.service.len() > 255 {
            return bad("service", "must be 1..=255 characters".into());
        }
        if self.racks.is_empty() {
            return bad("racks", "must list at least one rack id".into());
        }
        let r = &self.request;
        if r.max_k == 0 || r.max_k > limits::MAX_K {
            return bad("request.max_k", format!("must be in 1..={}", limits::MAX_K));
        }
        if r.default_k == 0 || r.default_k > r.max_k {
            return bad(
                "request.default_k",
                format!("must be in 1..=request.max_k ({})", r.max_k),
            );
        }
        if r.max_points < limits::MIN_POINTS || r.max_points > limits::MAX_POINTS {
            return bad(
                "request.max_points",
                format!("must be in {}..={}", limits::MIN_POINTS, limits::MAX_POINTS),
            );
        }
        if self.diffusion.steps == 0 || self.diffusion.steps > limits::MAX_STEPS {
            return bad("diffusion.steps", format!("must be in 1..={}", limits::MAX_STEPS));
        }
        let g = &self.gdc;
        // t_c indexes GDC's own re-noising schedule, not the reverse diffusion's steps.
        if g.t_c == 0 || g.t_c > TranslationRenoise::STEPS {
            return bad(
                "gdc.t_c",
                format!(
                    "must be in 1..={} (a step of GDC's re-noising schedule)",
                    TranslationRenoise::STEPS
                ),
            );
        }
        if g.proposals == 0 {
            return bad("gdc.proposals", "must be at least 1".into());
        }
        if !(g.beta_start > 0.0 && g.beta_start < 1.0) {
            return bad("gdc.beta_start", "must be in (0, 1) m²".into());
        }
        if !(g.z_step > 0.0 && g.z_max >= 0.0 && g.z_step <= g.z_max.max(g.z_step)) {
            return bad("gdc.z_step", "must be > 0 with gdc.z_max ≥ 0".into());
        }
        if !(g.unknown_mug_margin >= 0.0 && g.unknown_mug_margin < 0.02) {
            return bad("gdc.unknown_mug_margin", "must be in [0, 0.02) m".into());
        }
        if !(g.tolerance >= 0.0 && g.tolerance <= 0.005) {
            return bad("gdc.tolerance", "must be in [0, 0.005] m".into());
        }
        if g.max_iters > 10_000 {
            return bad("gdc.max_iters", "must be at most 10000".into());
        }
        let b = &self.batching;
        if b.max_batch == 0 || b.queue_bound < b.max_batch {
            return bad("batching.queue_bound", "must be ≥ batching.max_batch ≥ 1".into());
        }
        let i = &self.iceoryx2;
        if i.max_clients == 0 || i.max_nodes <= i.max_clients || i.max_active_requests_per_client == 0 {
            return bad(
                "iceoryx2.max_nodes",
                "need max_clients ≥ 1, max_nodes > max_clients, max_active_requests_per_client ≥ 1".into(),
            );
        }
        Ok(())
    }

    /// Stage 3: load the assets and resolve every id against them.
    pub fn check(self, path: &Path) -> Result<Checked, ConfigError> {
        self.validate(path)?;
        let assets = AssetLibrary::load(&self.assets).map_err(|source| ConfigError::Assets {
            path: path.to_path_buf(),
            source,
        })?;
        for entry in &self.racks {
            // A rack by path (a user's `lhgd rack import` JSON) or by id (the
            // paper's racks, or the rack family's).
            let found = if is_mug_path(entry) {
                Rack::load(Path::new(entry)).map(|_| ())
            } else {
                assets
                    .rack(entry)
                    .map(|_| ())
                    .or_else(|_| assets.load_family_rack(entry).map(|_| ()))
            };
            found.map_err(|source| ConfigError::Assets {
                path: path.to_path_buf(),
                source,
            })?;
        }
        let mut assets = assets;
        let mut config = self;
        let mut known = Vec::with_capacity(config.known_mugs.len());
        for entry in &config.known_mugs {
            if entry == "*" {
                known.push(entry.clone());
                continue;
            }
            if !is_mug_path(entry) {
                assets.mug(entry).map_err(|source| ConfigError::Assets {
                    path: path.to_path_buf(),
                    source,
                })?;
                known.push(entry.clone());
                continue;
            }
            // A user's mug by path: loaded like a shipped one and served as
            // known under its own id, which must not shadow another.
            let mug = Mug::load(Path::new(entry)).map_err(|source| ConfigError::Assets {
                path: path.to_path_buf(),
                source,
            })?;
            if assets.mug(&mug.meta.id).is_ok() {
                return Err(ConfigError::Invalid {
                    path: path.to_path_buf(),
                    key: "known_mugs",
                    problem: format!(
                        "{entry}: mug id `{}` is already taken by another mug; import it again with another --id",
                        mug.meta.id
                    ),
                });
            }
            known.push(mug.meta.id.clone());
            assets.mugs.push(mug);
        }
        config.known_mugs = known;
        // Stage 4: the model, its tables, the GDC models — exactly what serving
        // uses, over the assets read once above.
        let pipeline =
            Pipeline::with_assets(config.pipeline_config(), assets, &Device::flex()).map_err(|e| {
                ConfigError::Model {
                    path: path.to_path_buf(),
                    message: e.to_string(),
                }
            })?;
        Ok(Checked { config, pipeline })
    }

    /// The engine's view of this configuration.
    pub fn pipeline_config(&self) -> PipelineConfig {
        PipelineConfig {
            assets: self.assets.clone(),
            weights: self.weights.clone(),
            racks: self.racks.iter().filter(|r| !is_mug_path(r)).cloned().collect(),
            rack_files: self
                .racks
                .iter()
                .filter(|r| is_mug_path(r))
                .map(PathBuf::from)
                .collect(),
            known_mugs: self.known_mugs.clone(),
            steps: Some(self.diffusion.steps),
            gdc: self.gdc.clone(),
            max_k: self.request.max_k,
            max_points: self.request.max_points,
            inject_gdc_panic_seed: None,
        }
    }
}
