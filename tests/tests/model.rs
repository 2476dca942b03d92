//! The shipped weights: they load, they ground the instructions, and before any
//! GDC correction most candidates already thread the named hook's handle.
//! Bad weights and bad clouds give clear errors.

use burn::prelude::Device;
use lhgd_engine::geometry::{Pose, Vec3};
use lhgd_engine::language::{EmbeddingTable, ground};
use lhgd_engine::model::{self, ModelError, Sampler};
use lhgd_engine::scene::AssetLibrary;
use lhgd_engine::scene::success::hook_through_handle;
use lhgd_tests::committed_assets;
use rand::SeedableRng;

fn sampler(lib: &AssetLibrary) -> Sampler {
    let device = Device::flex();
    let (cfg, net) =
        model::load(&committed_assets().join("weights/lhgd"), &device).expect("shipped weights load");
    let racks: Vec<_> = lib.racks.iter().collect();
    Sampler::new(cfg, net, &racks, &device).unwrap()
}

/// Fraction of 32 candidates per hook instruction, on a seen mug, threaded through
/// the named hook before correction (the smoke bar is 50 %).
#[test]
fn shipped_diffusion_model_threads_the_named_hook() {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let table = EmbeddingTable::load(&committed_assets().join("weights/lhgd/language.json")).unwrap();
    let s = sampler(&lib);
    let mug = lib.mug("mug_train_000").unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let cloud = mug.sample_cloud(1024, &mut rng);
    let mut reqs = Vec::new();
    let mut which = Vec::new();
    for rack in &lib.racks {
        let facts = lhgd_engine::language::RackFacts::of(rack);
        for (h, hook) in rack.hooks.iter().enumerate() {
            let g = ground(&format!("place the mug on the {} rack", hook.label), &facts).unwrap();
            assert_eq!(g.hook, Some(h));
            let emb = table.get(&g.label).unwrap();
            reqs.push(
                s.prepare(&cloud, &rack.meta.id, emb, 32, 100 + reqs.len() as u64)
                    .unwrap(),
            );
            which.push((rack, h));
        }
    }
    let out: Vec<Vec<_>> = s.sample(&reqs).unwrap().into_iter().map(Result::unwrap).collect();
    let mut report = Vec::new();
    let mut total = 0;
    for (poses, (rack, h)) in out.iter().zip(&which) {
        assert_eq!(poses.len(), 32);
        let ok = poses
            .iter()
            .filter(|p| hook_through_handle(mug, p, rack, *h, &Pose::IDENTITY))
            .count();
        total += ok;
        report.push(format!("{}/{}: {ok}/32", rack.meta.id, rack.hooks[*h].label));
    }
    let rate = total as f64 / (32.0 * which.len() as f64);
    assert!(
        rate >= 0.5,
        "threaded before GDC: {:.0} % ({})",
        rate * 100.0,
        report.join(", ")
    );
}

#[test]
fn same_seed_same_poses_and_batch_mates_do_not_matter() {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let table = EmbeddingTable::load(&committed_assets().join("weights/lhgd/language.json")).unwrap();
    let s = sampler(&lib);
    let mug = lib.mug("mug_unseen_000").unwrap();
    let cloud = mug.sample_cloud(700, &mut rand_chacha::ChaCha8Rng::seed_from_u64(2));
    let emb = table.get("higher").unwrap();
    let a = s.prepare(&cloud, "rack_height", emb, 4, 9).unwrap();
    let b = s
        .prepare(&cloud, "rack_curve", table.get("curved").unwrap(), 3, 10)
        .unwrap();
    let run = |reqs: &[lhgd_engine::model::sampler::Prepared]| -> Vec<Vec<lhgd_engine::geometry::Pose>> {
        s.sample(reqs).unwrap().into_iter().map(Result::unwrap).collect()
    };
    let alone = run(std::slice::from_ref(&a));
    let together = run(&[b, a.clone()]);
    let again = run(&[a]);
    assert_eq!(alone, again, "same seed, same poses");
    // Bit for bit, not within a tolerance: batch mates change nothing.
    let bits = |p: &lhgd_engine::geometry::Pose| lhgd_engine::geometry::pose_to_array(p).map(f32::to_bits);
    assert_eq!(alone[0].len(), together[1].len());
    for (p, q) in alone[0].iter().zip(&together[1]) {
        assert_eq!(bits(p), bits(q), "{p:?} vs {q:?}");
    }
}

#[test]
fn bad_weights_and_clouds_are_clear_errors() {
    let device = Device::flex();
    let missing = model::load(std::path::Path::new("/nonexistent/weights"), &device)
        .err()
        .unwrap();
    assert!(matches!(missing, ModelError::MissingWeights { .. }), "{missing}");
    // A config.json from another architecture beside this record.
    let dir = tempfile::tempdir().unwrap();
    let src = committed_assets().join("weights/lhgd");
    std::fs::copy(src.join(model::RECORD_FILE), dir.path().join(model::RECORD_FILE)).unwrap();
    let mut cfg = model::TrainedConfig::load(&src).unwrap();
    cfg.net.d_model = 64;
    cfg.save(dir.path()).unwrap();
    let err = model::load(dir.path(), &device).err().unwrap();
    assert!(matches!(err, ModelError::Mismatch { .. }), "{err}");
    assert!(err.to_string().contains("does not match config.json"), "{err}");

    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let s = sampler(&lib);
    let table = EmbeddingTable::load(&committed_assets().join("weights/lhgd/language.json")).unwrap();
    let emb = table.get("higher").unwrap();
    let mut cloud = vec![Vec3::new(0.01, 0.0, 0.02); 600];
    cloud[5].y = f32::NAN;
    assert!(matches!(
        s.prepare(&cloud, "rack_height", emb, 2, 0),
        Err(ModelError::NonFinite(5))
    ));
    let few = vec![Vec3::ZERO; 10];
    assert!(matches!(
        s.prepare(&few, "rack_height", emb, 2, 0),
        Err(ModelError::TooFewPoints { found: 10, .. })
    ));
    assert!(matches!(
        s.prepare(&cloud[6..], "rack_red", emb, 2, 0),
        Err(ModelError::UnknownRack(_))
    ));
    assert!(matches!(
        s.prepare(&cloud[6..], "rack_height", &emb[..10], 2, 0),
        Err(ModelError::EmbeddingSize { .. })
    ));
    // 100 real points are resampled with replacement to the model's size, not rejected.
    assert!(s.prepare(&cloud[6..106], "rack_height", emb, 2, 0).is_ok());
}

/// The folded inference step (`model::infer`) against burn's step of the same
/// shipped weights, on a real request's tokens, at every kind of timestep.
#[test]
fn the_folded_step_matches_the_burn_network_on_the_shipped_weights() {
    use burn::prelude::Tensor;
    use lhgd_engine::model::infer::Scratch;
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let table = EmbeddingTable::load(&committed_assets().join("weights/lhgd/language.json")).unwrap();
    let s = sampler(&lib);
    let mug = lib.mug("mug_unseen_003").unwrap();
    let cloud = mug.sample_cloud(900, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
    let req = s
        .prepare(&cloud, "rack_tilt", table.get("lower").unwrap(), 7, 1)
        .unwrap();
    let device = s.device().clone();
    let d = s.config.net.d_model;
    let rows = 7;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let poses: Vec<f32> = (0..rows)
        .flat_map(|_| {
            let p = s.scheduler().sample_prior(&mut rng).unwrap();
            lhgd_engine::model::state_features(&p)
        })
        .collect();
    let ctx = Tensor::<1>::from_floats(req.context(), &device)
        .reshape([1, 3, d])
        .expand([rows as i64, 3, d as i64]);
    let pose_t = Tensor::<1>::from_floats(poses.as_slice(), &device).reshape([rows, 9]);
    let contexts = vec![req.tokens(); rows];
    let mut worst = 0f32;
    for t in [0.0f32, 0.02, 0.5, 0.98] {
        let want: Vec<f32> = s
            .model
            .step(ctx.clone(), pose_t.clone(), Tensor::<1>::full([rows], t, &device))
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let mut got = vec![0f32; rows * 6];
        s.fast.step(
            &contexts,
            &poses,
            &s.fast.time_table(t),
            &mut got,
            &mut Scratch::default(),
        );
        for (a, b) in got.iter().zip(&want) {
            worst = worst.max((a - b).abs() / b.abs().max(1.0));
        }
    }
    assert!(
        worst <= 1e-5,
        "folded step differs from burn by {worst:e} (relative)"
    );
}

/// The same request sampled in a 1-thread and a 2-thread pool, and with its
/// candidates split differently by batch mates: the same bits.
#[test]
fn poses_do_not_depend_on_the_thread_count() {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let table = EmbeddingTable::load(&committed_assets().join("weights/lhgd/language.json")).unwrap();
    let s = sampler(&lib);
    let mug = lib.mug("mug_unseen_001").unwrap();
    let cloud = mug.sample_cloud(800, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
    let a = s
        .prepare(&cloud, "rack_length", table.get("longer").unwrap(), 13, 21)
        .unwrap();
    let mate = s
        .prepare(&cloud, "rack_height", table.get("higher").unwrap(), 5, 22)
        .unwrap();
    let bits = |poses: &[Pose]| -> Vec<[u32; 7]> {
        poses
            .iter()
            .map(|p| lhgd_engine::geometry::pose_to_array(p).map(f32::to_bits))
            .collect()
    };
    let run = |threads: usize, reqs: &[lhgd_engine::model::Prepared], which: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| bits(s.sample(reqs).unwrap()[which].as_ref().unwrap()))
    };
    let one = run(1, std::slice::from_ref(&a), 0);
    assert_eq!(one.len(), 13);
    assert_eq!(one, run(2, std::slice::from_ref(&a), 0), "1 vs 2 threads");
    assert_eq!(
        one,
        run(3, &[mate.clone(), a.clone()], 1),
        "3 threads, behind a batch mate"
    );
    assert_eq!(one, run(2, &[mate, a], 1), "2 threads, behind a batch mate");
}

/// The folded step's output on the shipped weights, saved as bits when the
/// step was first folded (`tests/fixtures/folded_step_bits.json`): a change
/// to the inference code that is meant to be exact (a loop reordered, a
/// kernel retiled) must leave it bit for bit on both FMA paths; the portable
/// path (no FMA) rounds each product and stays within 1e-5 of it. Written
/// again only on purpose, with `LHGD_RECORD_FIXTURES=1`.
#[test]
fn the_folded_step_reproduces_its_saved_output() {
    use lhgd_engine::model::infer::{InferenceNet, Scratch};
    use lhgd_engine::model::kernel::Isa;
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let table = EmbeddingTable::load(&committed_assets().join("weights/lhgd/language.json")).unwrap();
    let s = sampler(&lib);
    let mug = lib.mug("mug_unseen_002").unwrap();
    let cloud = mug.sample_cloud(1000, &mut rand_chacha::ChaCha8Rng::seed_from_u64(8));
    let req = s
        .prepare(&cloud, "rack_height", table.get("higher").unwrap(), 4, 2)
        .unwrap();
    // 19 rows: whole and partial register tiles of every path.
    let rows = 19;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let poses: Vec<f32> = (0..rows)
        .flat_map(|_| {
            let p = s.scheduler().sample_prior(&mut rng).unwrap();
            lhgd_engine::model::state_features(&p)
        })
        .collect();
    let contexts = vec![req.tokens(); rows];
    let output = |fast: &InferenceNet| -> Vec<f32> {
        let mut all = Vec::new();
        for t in [0.02f32, 0.5, 0.98] {
            let mut out = vec![0f32; rows * 6];
            fast.step(
                &contexts,
                &poses,
                &fast.time_table(t),
                &mut out,
                &mut Scratch::default(),
            );
            all.extend(out);
        }
        all
    };
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/folded_step_bits.json");
    let fma = Isa::available().iter().copied().find(|i| *i != Isa::Portable);
    if std::env::var_os("LHGD_RECORD_FIXTURES").is_some() {
        let isa = fma.expect("the fixture is recorded on an FMA path");
        let bits: Vec<u32> = output(&InferenceNet::with_isa(&s.model, isa))
            .iter()
            .map(|v| v.to_bits())
            .collect();
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, serde_json::to_string(&bits).unwrap()).unwrap();
        eprintln!("recorded {}", path.display());
    }
    let saved: Vec<u32> = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let saved: Vec<f32> = saved.into_iter().map(f32::from_bits).collect();
    for &isa in Isa::available() {
        let got = output(&InferenceNet::with_isa(&s.model, isa));
        assert_eq!(got.len(), saved.len());
        if isa == Isa::Portable {
            for (a, b) in got.iter().zip(&saved) {
                assert!((a - b).abs() <= 1e-5 * b.abs().max(1.0), "{isa:?}: {a} vs {b}");
            }
        } else {
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&saved), "{isa:?} differs from the saved output");
        }
    }
}
