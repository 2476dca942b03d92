//! `lhgd dataset`: physics demonstrations and the training samples made from them.
//!
//! - [`demos`]: settling threaded mugs in rapier (Dataset 1 / Dataset 2).
//! - [`samples`]: random scenes around each demo, with the observed cloud.
//! - [`file`]: the versioned binary file and its reader.

pub mod demos;
pub mod file;
pub mod samples;

use indicatif::{ProgressBar, ProgressStyle};
use lhgd_engine::scene::AssetLibrary;
use lhgd_engine::scene::mug::MugSplit;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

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

/// Run every (training mug, hook) pair of `lib` in parallel, then derive the
/// samples. Deterministic for a seed whatever the thread count.
pub fn generate(
    lib: &AssetLibrary,
    params: &DemoParams,
    samples_per_demo: usize,
    cloud: &CloudOptions,
    progress: &ProgressBar,
) -> Dataset {
    let pairs: Vec<(usize, usize, usize)> = training_mugs(lib)
        .into_iter()
        .flat_map(|m| {
            lib.racks
                .iter()
                .enumerate()
                .flat_map(move |(r, rack)| (0..rack.hooks.len()).map(move |h| (m, r, h)))
        })
        .collect();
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
            let out = demos_for_pair(&lib.mugs[m], &lib.racks[r], h, params, &mut rng);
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
