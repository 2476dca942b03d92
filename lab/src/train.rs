//! `lhgd train`: fit the denoiser (or the regression baseline) on a physics dataset.
//!
//! Everything the network sees is canonical (DESIGN §3): the mug cloud in the
//! mug frame, the rack cloud in the rack frame, the goal pose of the mug frame
//! in the rack frame. Each epoch re-observes every sample's cloud from a newly
//! drawn initial pose (fresh surface samples, the dataset's noise and cropping),
//! relabels a fraction of samples with the "arbitrary" instruction (so one model
//! serves both "this hook" and "any hook"), and draws several (t, noise) pairs
//! per cloud so the PointNet runs once for many denoising targets.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::nn::loss::SmoothL1LossConfig;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use indicatif::{ProgressBar, ProgressStyle};
use lhgd_engine::geometry::{
    Pose, Real, Vec3, compose, inverse, pose, pose_from_array, random_rotation, so3_log,
};
use lhgd_engine::language::{ARBITRARY, EmbeddingTable};
use lhgd_engine::model::hook_frame::{DESCRIPTOR_LEN, hook_descriptor, hook_frame};
use lhgd_engine::model::{
    self, Conditioning, Denoiser, DenoiserConfig, ModelKind, Sampler, TrainedConfig, cloud_tensor, resample,
};
use lhgd_engine::scene::mug::MugSplit;
use lhgd_engine::scene::{AssetLibrary, Rack};
use lhgd_engine::schedule::{HybridScheduler, SchedulerConfig};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::dataset::file::Dataset;
use crate::dataset::samples::{CloudOptions, observe};
use crate::dataset::{RackSet, dataset_racks};

/// Training settings.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub data: Vec<PathBuf>,
    pub assets: PathBuf,
    /// The instruction table (`language.json`) the model is conditioned on;
    /// copied into `out` beside the weights.
    pub language: PathBuf,
    pub out: PathBuf,
    pub kind: ModelKind,
    pub epochs: usize,
    /// Clouds per batch.
    pub batch: usize,
    /// (t, noise) draws per cloud.
    pub draws: usize,
    pub lr: f64,
    pub seed: u64,
    /// Fraction of samples relabelled "arbitrary" each epoch.
    pub arbitrary_fraction: f64,
    pub train_steps: usize,
    pub checkpoint_every: usize,
    pub resume: bool,
    pub net: DenoiserConfig,
    pub quiet: bool,
}

/// One training item: which mug and rack view, which hook, the canonical goal.
#[derive(Debug, Clone)]
struct Item {
    mug: usize,
    /// Index of the rack cloud the network reads ([`Racks::views`]).
    view: usize,
    label: String,
    /// The hook's descriptor (hook conditioning), else `None`.
    descriptor: Option<Vec<f32>>,
    /// The goal in the rack frame (sentence) or the hook's frame (hook).
    goal: Pose,
    cloud: CloudOptions,
}

/// The racks a model trains on and the clouds it reads of them: one per rack
/// (sentence conditioning, the paper's racks) or one per hook of each
/// training rack of the family, in that hook's frame (hook conditioning).
struct Racks {
    conditioning: Conditioning,
    racks: Vec<Rack>,
    /// (rack, hook) of each view; the hook is `None` for sentence conditioning.
    views: Vec<(usize, Option<usize>)>,
}

impl Racks {
    /// The racks the datasets at `paths` were made on: the paper's, or the
    /// rack family's training racks (never a held-out or paper rack: the
    /// held-out guarantee for racks).
    fn of(lib: &AssetLibrary, datasets: &[(PathBuf, Dataset)]) -> Result<Racks> {
        let sets: Vec<RackSet> = datasets.iter().map(|(_, d)| d.racks).collect();
        let paths: Vec<&PathBuf> = datasets.iter().map(|(p, _)| p).collect();
        let family = sets.contains(&RackSet::Family);
        if family && sets.contains(&RackSet::Paper) {
            bail!(
                "{:?}: datasets of the paper's racks and of the rack family cannot be mixed: the \
                 paper's racks are test racks of a rack-general model",
                paths
            );
        }
        let (conditioning, racks) = if family {
            (Conditioning::Hook, dataset_racks(lib, RackSet::Family)?)
        } else {
            (Conditioning::Sentence, lib.racks.clone())
        };
        let views = match conditioning {
            Conditioning::Sentence => (0..racks.len()).map(|r| (r, None)).collect(),
            Conditioning::Hook => racks
                .iter()
                .enumerate()
                .flat_map(|(r, rack)| (0..rack.hooks.len()).map(move |h| (r, Some(h))))
                .collect(),
        };
        Ok(Racks {
            conditioning,
            racks,
            views,
        })
    }

    fn clouds(&self, cfg: &TrainedConfig) -> Vec<Vec<Vec3>> {
        self.racks
            .iter()
            .flat_map(|r| Sampler::rack_clouds(cfg, r).into_iter().map(|(_, c)| c))
            .collect()
    }
}

/// Per-epoch record written to `loss.csv`.
#[derive(Debug, Clone, Copy)]
pub struct EpochLog {
    pub epoch: usize,
    pub train: f64,
    pub val: f64,
    pub lr: f64,
    pub seconds: f64,
}

/// FNV-1a over a byte stream: a stable hash, the same on every machine and build.
fn fnv1a(bytes: impl IntoIterator<Item = u8>) -> u64 {
    bytes.into_iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

fn demo_is_validation(mug: &str, rack: &str, goal: &[Real; 7]) -> bool {
    // A stable hash of the demo identity: every sample of a demo lands on the same side.
    fnv1a(
        mug.bytes()
            .chain(rack.bytes())
            .chain(goal.iter().flat_map(|v| v.to_bits().to_le_bytes())),
    )
    .is_multiple_of(10)
}

/// A stable digest of a mug's identity and shape (FNV-1a over its id and
/// generator parameters, or its mesh when it has none): what `config.json`
/// records per training mug, so a later asset set that reuses an id for
/// another mug cannot hide a leak, and `lhgd eval` can refuse one.
pub fn mug_digest(m: &lhgd_engine::scene::Mug) -> String {
    let shape: Vec<u8> = match &m.meta.params {
        Some(p) => serde_json::to_string(p).expect("params serialise").into_bytes(),
        None => m
            .mesh
            .vertices
            .iter()
            .flat_map(|v| v.to_array())
            .flat_map(|c| c.to_le_bytes())
            .collect(),
    };
    format!("{:016x}", fnv1a(m.meta.id.bytes().chain(shape)))
}

/// What a model was trained on, for its `config.json` notes.
#[derive(Debug, Default)]
struct Provenance {
    /// Every mug a training or validation sample names: id → [`mug_digest`].
    mugs: std::collections::BTreeMap<String, String>,
    /// Every rack a sample names: id → [`rack_digest`].
    racks: std::collections::BTreeMap<String, String>,
    /// One entry per dataset file: path, variant, seed, sensor options.
    datasets: Vec<serde_json::Value>,
}

/// A stable digest of a rack's identity and shape, as [`mug_digest`] is of a mug's.
pub fn rack_digest(r: &Rack) -> String {
    let shape = serde_json::to_string(&r.meta.params).expect("params serialise");
    format!("{:016x}", fnv1a(r.meta.id.bytes().chain(shape.into_bytes())))
}

fn load_items(
    lib: &AssetLibrary,
    racks: &Racks,
    datasets: &[(PathBuf, Dataset)],
) -> Result<(Vec<Item>, Vec<Item>, Provenance)> {
    let (mut train, mut val) = (Vec::new(), Vec::new());
    let mut prov = Provenance::default();
    for (p, d) in datasets {
        prov.datasets.push(serde_json::json!({
            "path": p.display().to_string(),
            "variant": d.variant,
            "seed": d.seed,
            "demos_per_pair": d.demos_per_pair,
            "samples_per_demo": d.samples_per_demo,
            "cloud": d.cloud,
        }));
        for s in &d.samples {
            let mug = lib
                .mugs
                .iter()
                .position(|m| m.meta.id == s.mug)
                .with_context(|| {
                    format!("{}: sample names mug `{}` not in the assets", p.display(), s.mug)
                })?;
            // The held-out guarantee, enforced here as well as in `lhgd dataset`:
            // a file made elsewhere (an older build, another asset folder, a
            // hand edit) must not smuggle an unseen or user mug into a model.
            let split = lib.mugs[mug].meta.split;
            if split != MugSplit::Train {
                bail!(
                    "{}: sample names mug `{}` of the {split:?} split; only training mugs may be \
                     trained on (held-out mugs must stay unseen to the model). Regenerate the \
                     dataset with `lhgd dataset`, which uses the training split only",
                    p.display(),
                    s.mug
                );
            }
            // Only the racks this model may train on are looked up: a sample
            // naming a held-out (or, for a rack-general model, a paper) rack
            // is refused here.
            let rack = racks
                .racks
                .iter()
                .position(|r| r.meta.id == s.rack)
                .with_context(|| {
                    format!(
                        "{}: sample names rack `{}`, which is not a {} rack of the assets; held-out \
                         racks (and, for a rack-general model, the paper's test racks) are never \
                         trained on. Regenerate the dataset with `lhgd dataset`",
                        p.display(),
                        s.rack,
                        match racks.conditioning {
                            Conditioning::Sentence => "paper",
                            Conditioning::Hook => "training-family",
                        }
                    )
                })?;
            prov.mugs
                .entry(s.mug.clone())
                .or_insert_with(|| mug_digest(&lib.mugs[mug]));
            prov.racks
                .entry(s.rack.clone())
                .or_insert_with(|| rack_digest(&racks.racks[rack]));
            let goal = compose(
                &inverse(&pose_from_array(s.rack_pose)?),
                &pose_from_array(s.goal)?,
            );
            let (view, descriptor, goal) = match racks.conditioning {
                Conditioning::Sentence => (rack, None, goal),
                Conditioning::Hook => {
                    let Some(hook) = racks.racks[rack].hooks.get(s.hook) else {
                        bail!(
                            "{}: sample names hook {} of rack `{}`, which has {}",
                            p.display(),
                            s.hook,
                            s.rack,
                            racks.racks[rack].hooks.len()
                        );
                    };
                    let view = racks
                        .views
                        .iter()
                        .position(|&v| v == (rack, Some(s.hook)))
                        .expect("every hook of a training rack has a view");
                    (
                        view,
                        Some(hook_descriptor(hook)),
                        compose(&inverse(&hook_frame(hook)), &goal),
                    )
                }
            };
            let item = Item {
                mug,
                view,
                label: s.label.clone(),
                descriptor,
                goal,
                cloud: d.cloud,
            };
            if demo_is_validation(&s.mug, &s.rack, &s.goal_in_rack_key()) {
                val.push(item);
            } else {
                train.push(item);
            }
        }
    }
    if train.is_empty() {
        bail!(
            "no training samples in {:?}; make a dataset with `lhgd dataset`",
            datasets.iter().map(|(p, _)| p).collect::<Vec<_>>()
        );
    }
    Ok((train, val, prov))
}

trait DemoKey {
    fn goal_in_rack_key(&self) -> [Real; 7];
}

impl DemoKey for crate::dataset::samples::Sample {
    /// The goal in the rack frame identifies the demo (all its samples share it).
    fn goal_in_rack_key(&self) -> [Real; 7] {
        let g = compose(
            &inverse(&pose_from_array(self.rack_pose).expect("unit")),
            &pose_from_array(self.goal).expect("unit"),
        );
        // q and −q are one rotation: fix the sign, then round so float noise of
        // the composition cannot split one demo.
        let mut a = lhgd_engine::geometry::pose_to_array(&g);
        if a[3] < 0.0 {
            for v in &mut a[3..] {
                *v = -*v;
            }
        }
        a.map(|v| (v * 1e3).round() / 1e3)
    }
}

fn stats(items: &[Item]) -> ([Real; 3], [Real; 3]) {
    let n = items.len() as Real;
    let mean = items.iter().map(|i| i.goal.translation).sum::<Vec3>() / n;
    let var = items
        .iter()
        .map(|i| (i.goal.translation - mean).powf(2.0))
        .sum::<Vec3>()
        / n;
    (mean.to_array(), var.max(Vec3::splat(1e-6)).powf(0.5).to_array())
}

/// A batch on `device`: context inputs and the regression/denoising targets.
struct Batch {
    mug: Tensor<3>,
    rack_index: Tensor<1, Int>,
    language: Tensor<2>,
    pose: Tensor<2>,
    t: Tensor<1>,
    target: Tensor<2>,
}

#[allow(clippy::too_many_arguments)]
fn make_batch(
    items: &[&Item],
    lib: &AssetLibrary,
    table: &EmbeddingTable,
    cfg: &TrainedConfig,
    scheduler: &HybridScheduler,
    opts: &TrainOptions,
    rng: &mut ChaCha8Rng,
    device: &Device,
) -> Result<Batch> {
    let mut clouds = Vec::with_capacity(items.len());
    let mut lang = Vec::with_capacity(items.len() * cfg.net.language_dim);
    let mut views = Vec::with_capacity(items.len());
    let (mut feats, mut ts, mut targets) = (Vec::new(), Vec::new(), Vec::new());
    let t_max = scheduler.schedule().len();
    for it in items {
        let mug = &lib.mugs[it.mug];
        // Re-observe from a fresh initial pose, then back into the mug frame.
        let init = pose(random_rotation(rng), Vec3::new(0.4, 0.0, 0.2));
        let world = observe(
            mug,
            &init,
            &CloudOptions {
                points: cfg.net.mug_points,
                ..it.cloud
            },
            rng,
        );
        let inv = inverse(&init);
        let local: Vec<Vec3> = world
            .iter()
            .map(|p| inv.transform_point(Vec3::from(*p)))
            .collect();
        clouds.push(resample(&local, cfg.net.mug_points, 1, rng)?);
        match &it.descriptor {
            // A rack-general model is always told a hook ("any hook" spreads
            // the candidates over the hooks at inference).
            Some(d) => lang.extend_from_slice(d),
            None => {
                let label = if rng.random_bool(opts.arbitrary_fraction) {
                    ARBITRARY
                } else {
                    it.label.as_str()
                };
                lang.extend_from_slice(
                    table
                        .get(label)
                        .with_context(|| format!("label `{label}` not in the table"))?,
                );
            }
        }
        views.push(it.view as i64);
        let goal = pose(it.goal.rotation, cfg.normalise(it.goal.translation));
        for _ in 0..opts.draws {
            match cfg.kind {
                ModelKind::Diffusion => {
                    let t = rng.random_range(1..=t_max);
                    let (xt, noise) = scheduler.add_noise(&goal, t, rng)?;
                    feats.extend(model::state_features(&xt));
                    ts.push(t as f32 / t_max as f32);
                    targets.extend(noise[0].to_array());
                    targets.extend(noise[1].to_array());
                }
                ModelKind::Regression => {
                    feats.extend([0.0; 9]);
                    ts.push(0.0);
                    targets.extend(goal.translation.to_array());
                    targets.extend(so3_log(goal.rotation).to_array());
                }
            }
        }
    }
    let b = items.len();
    let m = b * opts.draws;
    Ok(Batch {
        mug: cloud_tensor(&clouds, device),
        rack_index: Tensor::<1, Int>::from_ints(views.as_slice(), device),
        language: Tensor::<1>::from_floats(lang.as_slice(), device).reshape([b, cfg.net.language_dim]),
        pose: Tensor::<1>::from_floats(feats.as_slice(), device).reshape([m, 9]),
        t: Tensor::<1>::from_floats(ts.as_slice(), device),
        target: Tensor::<1>::from_floats(targets.as_slice(), device).reshape([m, 6]),
    })
}

/// Forward a batch: context tokens once per cloud, repeated for every draw.
/// The rack tokens of every view are encoded once per batch when there are
/// fewer views than items (the paper's five racks), else only the batch's.
fn forward(model: &Denoiser, rack_clouds: &Tensor<3>, batch: &Batch, draws: usize, d: usize) -> Tensor<2> {
    let b = batch.rack_index.dims()[0];
    let racks = if rack_clouds.dims()[0] <= b {
        model
            .rack_token(rack_clouds.clone())
            .select(0, batch.rack_index.clone())
    } else {
        model.rack_token(rack_clouds.clone().select(0, batch.rack_index.clone()))
    };
    let (m, l) = model.mug_and_language_tokens(batch.mug.clone(), batch.language.clone());
    let ctx = Tensor::stack::<3>(vec![m, racks, l], 1)
        .unsqueeze_dim::<4>(1)
        .expand([b as i64, draws as i64, 3, d as i64])
        .reshape([b * draws, 3, d]);
    model.step(ctx, batch.pose.clone(), batch.t.clone())
}

/// Whether epoch `this` replaces the best so far: a lower validation loss;
/// a NaN one never replaces a real one.
fn improves(best: Option<EpochLog>, this: &EpochLog) -> bool {
    best.is_none_or(|b| this.val < b.val || (b.val.is_nan() && !this.val.is_nan()))
}

/// Learning rate: linear warm-up over the first epoch, cosine decay to 1 %.
fn lr_at(opts: &TrainOptions, step: usize, total: usize, warmup: usize) -> f64 {
    if step < warmup {
        return opts.lr * (step + 1) as f64 / warmup as f64;
    }
    let p = (step - warmup) as f64 / (total - warmup).max(1) as f64;
    opts.lr * (0.01 + 0.99 * 0.5 * (1.0 + (std::f64::consts::PI * p).cos()))
}

/// What [`train`] returns: every epoch's losses, and the epoch whose weights
/// were written (the lowest validation loss).
#[derive(Debug, Clone)]
pub struct Trained {
    pub logs: Vec<EpochLog>,
    pub kept: EpochLog,
}

/// The folder (inside the model's) holding the weights of the epoch with the
/// lowest validation loss so far; it survives a `--resume`.
pub const BEST_DIR: &str = "best";

/// Train and write `config.json`, `model.bpk`, `loss.csv` (and checkpoints) to
/// `opts.out`. The weights written are those of the epoch with the lowest
/// validation loss, not the last epoch's: a baseline that starts to overfit
/// (the regression network does) is judged at its best, and `config.json`
/// says which epoch that was.
pub fn train(opts: &TrainOptions) -> Result<Trained> {
    std::fs::create_dir_all(&opts.out).with_context(|| format!("creating {}", opts.out.display()))?;
    let lib = AssetLibrary::load(&opts.assets).context("loading assets")?;
    let table = EmbeddingTable::load(&opts.language)?;
    // Each file read once: which racks it was made on decides the model's
    // conditioning, and its samples are the items.
    let datasets: Vec<(PathBuf, Dataset)> = opts
        .data
        .iter()
        .map(|p| Dataset::read(p).map(|d| (p.clone(), d)))
        .collect::<Result<_, _>>()?;
    let racks = Racks::of(&lib, &datasets)?;
    let (train_items, val_items, provenance) = load_items(&lib, &racks, &datasets)?;
    drop(datasets);
    let (mean, std) = stats(&train_items);
    let mut net = opts.net.clone();
    if racks.conditioning == Conditioning::Hook {
        net.language_dim = DESCRIPTOR_LEN;
    }
    let cfg = TrainedConfig {
        kind: opts.kind,
        conditioning: racks.conditioning,
        net,
        scheduler: SchedulerConfig::default_for(opts.train_steps),
        translation_mean: mean,
        translation_std: std,
        language_encoder: table.encoder.clone(),
        rack_cloud_seed: 7,
        notes: serde_json::json!({}),
    };
    let scheduler = HybridScheduler::new(cfg.scheduler.clone())?;
    let device = Device::flex();
    let ad = device.clone().autodiff();
    ad.seed(opts.seed);
    let ckpt = opts.out.join("checkpoint");
    let best_dir = opts.out.join(BEST_DIR);
    let mut start_epoch = 0;
    let mut model: Denoiser = cfg.net.init(&ad);
    let mut logs: Vec<EpochLog> = Vec::new();
    if opts.resume && ckpt.join(model::RECORD_FILE).exists() {
        let (ccfg, _) = model::load(&ckpt, &device)?;
        if ccfg.net != cfg.net || ccfg.kind != cfg.kind {
            bail!(
                "{}: checkpoint was trained with other settings; drop --resume or match them",
                ckpt.display()
            );
        }
        let record = burn::store::ModuleRecord::load(ckpt.join(model::RECORD_FILE))
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        model = model.load_record(record);
        start_epoch = ccfg.notes["epoch"].as_u64().unwrap_or(0) as usize;
        logs = read_csv(&opts.out.join("loss.csv"));
        logs.retain(|l| l.epoch <= start_epoch);
    }
    // A resumed run on other datasets continues the weights, not the record:
    // what the finished run before it was trained on is carried into the
    // notes (and its mugs and racks into the digests the held-out checks
    // read), and its best epoch, judged on another validation set, is not
    // compared with this run's.
    let prior: Option<serde_json::Value> = if start_epoch > 0 {
        TrainedConfig::load(&opts.out).ok().map(|c| c.notes)
    } else {
        None
    };
    let data_names: Vec<String> = opts.data.iter().map(|p| p.display().to_string()).collect();
    let other_data = prior
        .as_ref()
        .is_some_and(|n| n["data"] != serde_json::json!(data_names));
    // The best epoch so far, trusted only if its weights are on disk (a run
    // resumed from a checkpoint written before this folder existed starts over).
    let mut best: Option<EpochLog> = TrainedConfig::load(&best_dir)
        .ok()
        .and_then(|c| c.notes["epoch"].as_u64())
        .and_then(|e| logs.iter().find(|l| l.epoch == e as usize).copied())
        .filter(|_| !other_data);
    let rack_clouds = racks.clouds(&cfg);
    let rack_t = cloud_tensor(&rack_clouds, &ad);
    let rack_v = cloud_tensor(&rack_clouds, &device);
    let mut optim = AdamWConfig::new().with_weight_decay(1e-4).init();
    let loss_fn = SmoothL1LossConfig::new().init();
    let per_epoch = train_items.len().div_ceil(opts.batch);
    let total = per_epoch * opts.epochs;
    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} it {elapsed} (eta {eta}) {msg}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("train {:?}", opts.kind).to_lowercase());
    bar.set_position((start_epoch * per_epoch) as u64);
    let d = cfg.net.d_model;
    // Seconds already trained before a resume, so `loss.csv` and the notes
    // report the whole run's time.
    let before = logs.last().map_or(0.0, |l| l.seconds);
    let t0 = Instant::now();
    for epoch in start_epoch..opts.epochs {
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
        rng.set_stream(epoch as u64);
        let mut order: Vec<&Item> = train_items.iter().collect();
        order.shuffle(&mut rng);
        let mut sum = 0.0;
        for (i, chunk) in order.chunks(opts.batch).enumerate() {
            let step = epoch * per_epoch + i;
            let lr = lr_at(opts, step, total, per_epoch);
            let batch = make_batch(chunk, &lib, &table, &cfg, &scheduler, opts, &mut rng, &ad)?;
            let pred = forward(&model, &rack_t, &batch, opts.draws, d);
            let loss = loss_fn.forward(pred, batch.target.clone()).mean();
            let value = loss.clone().into_scalar::<f32>() as f64;
            if !value.is_finite() {
                bail!("loss became {value} at epoch {epoch}, iteration {i}; lower --lr");
            }
            sum += value;
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optim.step(lr, model, grads);
            bar.inc(1);
            bar.set_message(format!("epoch {} loss {:.4}", epoch + 1, sum / (i + 1) as f64));
        }
        let val = validate(
            &model.valid(),
            &rack_v,
            &val_items,
            &lib,
            &table,
            &cfg,
            &scheduler,
            opts,
            &device,
        )?;
        logs.push(EpochLog {
            epoch: epoch + 1,
            train: sum / per_epoch as f64,
            val,
            lr: lr_at(opts, (epoch + 1) * per_epoch - 1, total, per_epoch),
            seconds: before + t0.elapsed().as_secs_f64(),
        });
        write_csv(&opts.out.join("loss.csv"), &logs)?;
        let this = logs[logs.len() - 1];
        if improves(best, &this) {
            let mut c = cfg.clone();
            c.notes = serde_json::json!({ "epoch": this.epoch, "val_loss": this.val });
            model::save(&best_dir, &c, model.valid())?;
            best = Some(this);
        }
        if bar.is_hidden() && !opts.quiet {
            // No terminal (a log file, CI): one line per epoch instead of the bar.
            let l = logs[logs.len() - 1];
            eprintln!(
                "epoch {}/{}: train loss {:.4}, validation loss {:.4}, lr {:.2e}, {:.0} s",
                l.epoch, opts.epochs, l.train, l.val, l.lr, l.seconds
            );
        }
        if (epoch + 1).is_multiple_of(opts.checkpoint_every) || epoch + 1 == opts.epochs {
            let mut c = cfg.clone();
            c.notes = serde_json::json!({ "epoch": epoch + 1 });
            model::save(&ckpt, &c, model.valid())?;
        }
    }
    bar.finish();
    let Some(kept) = best else {
        bail!(
            "no epoch was trained: --epochs {} and the checkpoint is at epoch {start_epoch}",
            opts.epochs
        );
    };
    let mut final_cfg = cfg.clone();
    let last = logs.last().copied();
    let mut mug_digests = provenance.mugs.clone();
    let mut rack_digests = provenance.racks.clone();
    let mut earlier = Vec::new();
    if let Some(n) = prior.as_ref().filter(|_| other_data) {
        for (into, key) in [
            (&mut mug_digests, "train_mug_digests"),
            (&mut rack_digests, "train_rack_digests"),
        ] {
            for (id, d) in n[key].as_object().into_iter().flatten() {
                into.entry(id.clone())
                    .or_insert_with(|| d.as_str().unwrap_or_default().to_string());
            }
        }
        earlier.extend(n["earlier_runs"].as_array().cloned().unwrap_or_default());
        earlier.push(serde_json::json!({
            "data": n["data"], "datasets": n["datasets"], "epochs": n["epochs"],
            "final_val_loss": n["final_val_loss"],
        }));
    }
    final_cfg.notes = serde_json::json!({
        "data": opts.data.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "epochs": opts.epochs,
        "train_samples": train_items.len(),
        "val_samples": val_items.len(),
        "final_train_loss": last.map(|l| l.train),
        "final_val_loss": last.map(|l| l.val),
        "train_seconds": last.map(|l| l.seconds),
        "kept_epoch": kept.epoch,
        "kept_val_loss": kept.val,
        "seed": opts.seed,
        "datasets": provenance.datasets,
        "train_mug_count": mug_digests.len(),
        "train_mug_digests": mug_digests,
        "conditioning": cfg.conditioning,
        "train_rack_count": rack_digests.len(),
        "train_rack_digests": rack_digests,
        // The runs this one resumed from, on other datasets (oldest first).
        "earlier_runs": earlier,
        "lr": opts.lr,
        "batch": opts.batch,
        "draws": opts.draws,
        // A rack-general model is always told a hook: nothing is relabelled.
        "arbitrary_fraction": match cfg.conditioning {
            Conditioning::Sentence => opts.arbitrary_fraction,
            Conditioning::Hook => 0.0,
        },
    });
    let (_, kept_model) = model::load(&best_dir, &device)?;
    model::save(&opts.out, &final_cfg, kept_model)?;
    // The table belongs to the model (its labels' embeddings are what the
    // network was conditioned on): the model folder carries its own copy.
    let beside = opts.out.join(model::LANGUAGE_FILE);
    if !same_file(&opts.language, &beside) {
        std::fs::copy(&opts.language, &beside)
            .with_context(|| format!("copying {} to {}", opts.language.display(), beside.display()))?;
    }
    crate::plot::loss_curve(&logs, &opts.out.join("loss.png"))?;
    Ok(Trained { logs, kept })
}

#[allow(clippy::too_many_arguments)]
fn validate(
    model: &Denoiser,
    rack_clouds: &Tensor<3>,
    items: &[Item],
    lib: &AssetLibrary,
    table: &EmbeddingTable,
    cfg: &TrainedConfig,
    scheduler: &HybridScheduler,
    opts: &TrainOptions,
    device: &Device,
) -> Result<f64> {
    if items.is_empty() {
        return Ok(f64::NAN);
    }
    // A fixed seed: the validation loss of two epochs is comparable.
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0xfeed);
    let loss_fn = SmoothL1LossConfig::new().init();
    let refs: Vec<&Item> = items.iter().collect();
    let mut sum = 0.0;
    let mut n = 0;
    for chunk in refs.chunks(opts.batch) {
        let batch = make_batch(chunk, lib, table, cfg, scheduler, opts, &mut rng, device)?;
        let pred = forward(model, rack_clouds, &batch, opts.draws, cfg.net.d_model);
        sum += loss_fn.forward(pred, batch.target).mean().into_scalar::<f32>() as f64;
        n += 1;
    }
    Ok(sum / n as f64)
}

/// Whether two paths name the same existing file.
fn same_file(a: &Path, b: &Path) -> bool {
    matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}

fn write_csv(path: &Path, logs: &[EpochLog]) -> Result<()> {
    let mut f = std::fs::File::create(path).with_context(|| format!("writing {}", path.display()))?;
    writeln!(f, "epoch,train_loss,val_loss,lr,seconds")?;
    for l in logs {
        writeln!(
            f,
            "{},{:.6},{:.6},{:.3e},{:.1}",
            l.epoch, l.train, l.val, l.lr, l.seconds
        )?;
    }
    Ok(())
}

fn read_csv(path: &Path) -> Vec<EpochLog> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            Some(EpochLog {
                epoch: v.first()?.parse().ok()?,
                train: v.get(1)?.parse().ok()?,
                val: v.get(2)?.parse().ok()?,
                lr: v.get(3)?.parse().ok()?,
                seconds: v.get(4)?.parse().ok()?,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn epoch(epoch: usize, val: f64) -> EpochLog {
        EpochLog {
            epoch,
            train: 0.0,
            val,
            lr: 0.0,
            seconds: 0.0,
        }
    }

    #[test]
    fn the_kept_epoch_is_the_lowest_validation_loss() {
        let vals = [0.5, 0.3, 0.4, f64::NAN, 0.35];
        let mut best = None;
        for (i, v) in vals.iter().enumerate() {
            let e = epoch(i + 1, *v);
            if improves(best, &e) {
                best = Some(e);
            }
        }
        assert_eq!(best.map(|b| b.epoch), Some(2));
        // A NaN first epoch is replaced by the first real loss.
        assert!(improves(Some(epoch(1, f64::NAN)), &epoch(2, 1.0)));
        assert!(
            !improves(Some(epoch(1, 1.0)), &epoch(2, 1.0)),
            "ties keep the earlier epoch"
        );
    }
}
