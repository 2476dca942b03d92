//! The denoiser on CPU: one step at batch 1 / 32 / 256 on burn-flex and
//! burn-ndarray (the training and reference path) and folded (`model::infer`,
//! the inference path) on every kernel path this CPU has; the per-request
//! encoders; 50 burn steps of 32 candidates (what sampling cost before the
//! folding) against full sampling of 32 candidates × 50 steps.
//! Weights are random: cost does not depend on their values.

// The daemon's allocator: burn allocates per op, and timings must match the daemon's.
#[global_allocator]
static ALLOCATOR: lhgd_daemon::MiMalloc = lhgd_daemon::MiMalloc;

use burn::prelude::*;
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use lhgd_benches::assets;
use lhgd_engine::geometry::Vec3;
use lhgd_engine::model::{DenoiserConfig, ModelKind, Sampler, TrainedConfig};
use lhgd_engine::schedule::SchedulerConfig;
use rand::SeedableRng;
use std::hint::black_box;

fn config() -> TrainedConfig {
    TrainedConfig {
        kind: ModelKind::Diffusion,
        conditioning: Default::default(),
        net: DenoiserConfig::new(),
        scheduler: SchedulerConfig::default_for(50),
        translation_mean: [0.0; 3],
        translation_std: [0.1; 3],
        language_encoder: "bench".into(),
        rack_cloud_seed: 7,
        notes: serde_json::Value::Null,
    }
}

#[allow(deprecated)]
fn devices() -> Vec<(&'static str, Device)> {
    vec![("flex", Device::flex()), ("ndarray", Device::ndarray())]
}

fn bench(c: &mut Criterion) {
    let lib = assets();
    let racks: Vec<_> = lib.racks.iter().collect();
    let mug = lib.mug("mug_train_000").unwrap();
    let cloud: Vec<Vec3> = mug.sample_cloud(1024, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
    let lang = vec![0.05f32; 384];
    for (name, device) in devices() {
        let cfg = config();
        let net = cfg.net.init(&device);
        let d = cfg.net.d_model;
        let mut g = c.benchmark_group(format!("network step ({name})"));
        for b in [1usize, 32, 256] {
            let ctx = Tensor::<3>::random([b, 3, d], burn::tensor::Distribution::Default, &device);
            let pose = Tensor::<2>::random([b, 9], burn::tensor::Distribution::Default, &device);
            let t = Tensor::<1>::full([b], 0.5, &device);
            g.bench_with_input(BenchmarkId::from_parameter(b), &b, |bch, _| {
                bch.iter(|| {
                    let out = net.step(ctx.clone(), pose.clone(), t.clone());
                    black_box(out.into_data())
                })
            });
        }
        g.finish();
        if name == "flex" {
            folded(c, &net, d);
            let ctx = Tensor::<3>::random([32, 3, d], burn::tensor::Distribution::Default, &device);
            let pose = Tensor::<2>::random([32, 9], burn::tensor::Distribution::Default, &device);
            let mut g = c.benchmark_group("burn reference");
            g.sample_size(10);
            g.bench_function("K=32, 50 steps", |b| {
                b.iter(|| {
                    for k in 0..50 {
                        let t = Tensor::<1>::full([32], k as f32 / 50.0, &device);
                        black_box(net.step(ctx.clone(), pose.clone(), t).into_data());
                    }
                })
            });
            g.finish();
        }
        let sampler = Sampler::new(cfg, net, &racks, &device).unwrap();
        c.bench_function(&format!("prepare request: mug + language tokens ({name})"), |b| {
            b.iter(|| {
                sampler
                    .prepare(black_box(&cloud), "rack_height", &lang, 32, 1)
                    .unwrap()
            })
        });
        if name == "flex" {
            let req = sampler.prepare(&cloud, "rack_height", &lang, 32, 1).unwrap();
            let mut g = c.benchmark_group("full sampling (folded)");
            g.sample_size(10);
            g.bench_function("K=32, 50 steps", |b| {
                b.iter(|| sampler.sample(black_box(std::slice::from_ref(&req))).unwrap())
            });
            g.finish();
        }
    }
}

/// One folded step per kernel path, on one thread.
fn folded(c: &mut Criterion, net: &lhgd_engine::model::Denoiser, d: usize) {
    use lhgd_engine::model::infer::{InferenceNet, Scratch};
    use lhgd_engine::model::kernel::Isa;
    for &isa in Isa::available() {
        let fast = InferenceNet::with_isa(net, isa);
        let table = fast.token_table(&vec![0.3f32; 3 * d]);
        let time = fast.time_table(0.5);
        let mut g = c.benchmark_group(format!("folded step ({})", isa.name()));
        for b in [1usize, 32, 256] {
            let contexts = vec![&table; b];
            let pose = vec![0.2f32; 9 * b];
            let mut out = vec![0f32; 6 * b];
            let mut scratch = Scratch::default();
            g.bench_with_input(BenchmarkId::from_parameter(b), &b, |bch, _| {
                bch.iter(|| fast.step(&contexts, black_box(&pose), &time, &mut out, &mut scratch))
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
