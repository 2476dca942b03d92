//! The denoiser on CPU: one step at batch 1 / 32 / 256, the per-request
//! encoders, and full sampling of 32 candidates × 50 steps — on burn-flex (the
//! default) and burn-ndarray, so the faster backend is a measured choice.
//! Weights are random: cost does not depend on their values.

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
        let sampler = Sampler::new(cfg, net, &racks, &device).unwrap();
        c.bench_function(&format!("prepare request: mug + language tokens ({name})"), |b| {
            b.iter(|| {
                sampler
                    .prepare(black_box(&cloud), "rack_height", &lang, 32, 1)
                    .unwrap()
            })
        });
        let req = sampler.prepare(&cloud, "rack_height", &lang, 32, 1).unwrap();
        let mut g = c.benchmark_group(format!("full sampling ({name})"));
        g.sample_size(10);
        g.bench_function("K=32, 50 steps", |b| {
            b.iter(|| sampler.sample(black_box(std::slice::from_ref(&req))).unwrap())
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
