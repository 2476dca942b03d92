//! `lhgd dataset`: physics demonstrations and the training samples made from them.
//!
//! - [`demos`]: settling threaded mugs in rapier (Dataset 1 / Dataset 2).
//! - [`samples`]: random scenes around each demo, with the observed cloud.
//! - [`file`]: the versioned binary file and its reader.

pub mod demos;
pub mod file;
pub mod samples;

use indicatif::{ProgressBar, ProgressStyle};
use lhgd_engine::scene::mug::MugSplit;
use lhgd_engine::scene::rack_family::RackSplit;
use lhgd_engine::scene::{AssetLibrary, Rack};
use rand::SeedableRng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use demos::{DemoParams, demos_for_pair, pair_rng};
use file::Dataset;
use samples::{CloudOptions, sample_from_demo};

/// RNG stream base of the sample stage (disjoint from the pair streams).
const SAMPLE_STREAM: u64 = 1 << 40;

/// The mugs a dataset may be made from: the training split only. Every other
/// split (unseen instances, user mugs) is held out of every dataset by this
/// filter, and `lhgd train` refuses a sample of any of them as well
/// ([`crate::train`]), so a held-out mug cannot reach a model by either path.
pub fn training_mugs(lib: &AssetLibrary) -> Vec<usize> {
    (0..lib.mugs.len())
        .filter(|&m| lib.mugs[m].meta.split == MugSplit::Train)
        .collect()
}

/// Which racks a dataset is made on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum RackSet {
    /// The paper's five racks, every training mug on every hook.
    Paper,
    /// The training racks of the broad rack family, each hook with a few
    /// training mugs drawn per hook (`--mugs-per-hook`): what a rack-general
    /// model trains on. Held-out and paper racks never enter it.
    Family,
}

/// The racks a dataset of `set` may be made on: for the family, the `Train`
/// split only (the held-out guarantee for racks, as [`training_mugs`] is for mugs).
pub fn dataset_racks(lib: &AssetLibrary, set: RackSet) -> Result<Vec<Rack>, lhgd_engine::scene::SceneError> {
    match set {
        RackSet::Paper => Ok(lib.racks.clone()),
        RackSet::Family => lib.load_family(&[RackSplit::Train]),
    }
}

/// RNG stream base of the family's per-hook mug draws.
const MUG_DRAW_STREAM: u64 = 1 << 41;
/// Free play a mug's opening keeps around a hook's section (m).
const OPENING_PLAY: f32 = 0.0005;

/// The (mug, rack, hook) pairs of a dataset: every training mug on every hook
/// (paper racks), or `mugs_per_hook` training mugs drawn per hook among those
/// whose opening admits the rod (family racks; one RNG stream per hook).
pub fn pairs(
    lib: &AssetLibrary,
    racks: &[Rack],
    set: RackSet,
    mugs_per_hook: usize,
    seed: u64,
) -> Vec<(usize, usize, usize)> {
    let mugs = training_mugs(lib);
    let hooks: Vec<(usize, usize)> = racks
        .iter()
        .enumerate()
        .flat_map(|(r, rack)| (0..rack.hooks.len()).map(move |h| (r, h)))
        .collect();
    match set {
        RackSet::Paper => mugs
            .iter()
            .flat_map(|&m| hooks.iter().map(move |&(r, h)| (m, r, h)))
            .collect(),
        RackSet::Family => hooks
            .iter()
            .flat_map(|&(r, h)| {
                let rod = racks[r].hooks[h].section.bounding_radius();
                let fits: Vec<usize> = mugs
                    .iter()
                    .copied()
                    .filter(|&m| {
                        lib.mugs[m]
                            .meta
                            .handle_opening
                            .is_some_and(|o| o.clearance >= rod + OPENING_PLAY)
                    })
                    .collect();
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(MUG_DRAW_STREAM + ((r as u64) << 4) + h as u64);
                fits.sample(&mut rng, mugs_per_hook)
                    .map(|&m| (m, r, h))
                    .collect::<Vec<_>>()
            })
            .collect(),
    }
}

/// The paper's dataset: every training mug on every hook of `lib.racks`.
pub fn generate(
    lib: &AssetLibrary,
    params: &DemoParams,
    samples_per_demo: usize,
    cloud: &CloudOptions,
    progress: &ProgressBar,
) -> Dataset {
    generate_on(
        lib,
        &lib.racks,
        RackSet::Paper,
        0,
        params,
        samples_per_demo,
        cloud,
        progress,
    )
}

/// Run every pair of `lib` on `racks` in parallel, then derive the samples.
/// Deterministic for a seed whatever the thread count.
#[allow(clippy::too_many_arguments)]
pub fn generate_on(
    lib: &AssetLibrary,
    racks: &[Rack],
    set: RackSet,
    mugs_per_hook: usize,
    params: &DemoParams,
    samples_per_demo: usize,
    cloud: &CloudOptions,
    progress: &ProgressBar,
) -> Dataset {
    let pairs = pairs(lib, racks, set, mugs_per_hook, params.seed);
    progress.set_length(pairs.len() as u64);
    progress.set_style(
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} pairs, {elapsed} (eta {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    progress.set_prefix("settling");
    let results: Vec<_> = pairs
        .par_iter()
        .map(|&(m, r, h)| {
            let mut rng = pair_rng(params.seed, m, r, h);
            let out = demos_for_pair(&lib.mugs[m], &racks[r], h, params, &mut rng);
            progress.inc(1);
            out
        })
        .collect();
    progress.finish();
    let mut demos = Vec::new();
    let mut reports = Vec::new();
    for (d, r) in results {
        demos.extend(d);
        reports.push(r);
    }
    let samples = demos
        .par_iter()
        .enumerate()
        .flat_map_iter(|(i, demo)| {
            let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
            rng.set_stream(SAMPLE_STREAM + i as u64);
            let mug = lib.mug(&demo.mug).expect("demos name library mugs");
            (0..samples_per_demo)
                .map(|_| sample_from_demo(demo, mug, cloud, &mut rng))
                .collect::<Vec<_>>()
        })
        .collect();
    Dataset {
        racks: set,
        variant: params.variant,
        seed: params.seed,
        demos_per_pair: params.demos,
        samples_per_demo,
        cloud: *cloud,
        demos,
        samples,
        reports,
    }
}
