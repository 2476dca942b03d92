//! Physics and dataset: a threaded mug hangs, a mug beside the hook falls,
//! datasets are reproducible for a seed whatever the thread count, and the
//! dataset file rejects wrong, old, truncated and corrupted files.

use std::path::Path;

use indicatif::ProgressBar;
use lhgd::dataset::demos::{DemoParams, Variant};
use lhgd::dataset::file::{Dataset, DatasetError};
use lhgd::dataset::generate;
use lhgd::dataset::samples::CloudOptions;
use lhgd::physics::drop_test;
use lhgd_engine::geometry::{Pose, Rot, Vec3, compose, pose, pose_from_array, so3_exp};
use lhgd_engine::scene::{AssetLibrary, HangSide, hang_pose};

fn library() -> AssetLibrary {
    AssetLibrary::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets")).unwrap()
}

/// Two training mugs, one held-out mug and two racks: enough to exercise
/// every path quickly, the held-out filter included.
fn small_library() -> AssetLibrary {
    let lib = library();
    AssetLibrary {
        root: lib.root.clone(),
        seed: lib.seed,
        mugs: vec![
            lib.mug("mug_train_003").unwrap().clone(),
            lib.mug("mug_unseen_001").unwrap().clone(),
            lib.mug("mug_train_006").unwrap().clone(),
        ],
        racks: vec![
            lib.rack("rack_tilt").unwrap().clone(),
            lib.rack("rack_section").unwrap().clone(),
        ],
        family: Vec::new(),
        generated_family: Vec::new(),
    }
}

fn world() -> Pose {
    pose(so3_exp(Vec3::new(0.0, 0.0, 1.3)), Vec3::new(0.6, 0.1, 0.0))
}

#[test]
fn a_mug_threaded_through_its_handle_settles_and_hangs() {
    let lib = library();
    for (mug_id, rack_id) in [("mug_train_000", "rack_height"), ("mug_unseen_002", "rack_curve")] {
        let (mug, rack) = (lib.mug(mug_id).unwrap(), lib.rack(rack_id).unwrap());
        for hook in 0..2 {
            let start = compose(
                &world(),
                &hang_pose(mug, rack, hook, HangSide::Right, 0.6).unwrap(),
            );
            let t = drop_test(mug, &start, rack, &world());
            assert!(
                t.hangs && t.hook == Some(hook),
                "{mug_id} on {rack_id}/{hook}: {t:?}"
            );
            // It hangs lower than it started (it slid onto the handle's top) but not far.
            let dz = start.translation.z - t.final_pose.translation.z;
            assert!((-0.002..0.06).contains(&dz), "{mug_id}: dropped {dz} m");
        }
    }
}

#[test]
fn a_mug_released_beside_the_hook_falls() {
    let lib = library();
    let (mug, rack) = (
        lib.mug("mug_train_001").unwrap(),
        lib.rack("rack_length").unwrap(),
    );
    let hung = compose(&world(), &hang_pose(mug, rack, 0, HangSide::Left, 0.6).unwrap());
    // 5 cm sideways, perpendicular to the rod and horizontal: the hook is no longer in the handle.
    let (_, d) = rack.hooks[0].point_at(0.6);
    let side = world().rotation * Vec3::Z.cross(d);
    let beside = compose(&pose(Rot::IDENTITY, side * 0.05), &hung);
    let t = drop_test(mug, &beside, rack, &world());
    assert!(!t.hangs && t.hook.is_none(), "{t:?}");
    assert!(
        t.final_pose.translation.z < beside.translation.z - 0.05,
        "it fell"
    );
}

#[test]
fn same_seed_same_dataset_on_one_or_two_threads() {
    let lib = small_library();
    let params = DemoParams::new(2, Variant::Ds2, 42);
    let cloud = CloudOptions {
        points: 256,
        noise_std: 0.001,
        single_view: 0.5,
        outliers: 0.01,
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| generate(&lib, &params, 3, &cloud, &ProgressBar::hidden()))
    };
    let a = run(1);
    let b = run(2);
    assert_eq!(a.to_bytes(), b.to_bytes(), "thread count changed the dataset");
    // 2 training mugs × 2 racks × 2 hooks × 2 demos: the held-out mug gives none.
    assert_eq!(a.demos.len(), 2 * 2 * 2 * 2, "{:?}", a.reports);
    assert!(
        a.demos.iter().all(|d| d.mug != "mug_unseen_001")
            && a.samples.iter().all(|s| s.mug != "mug_unseen_001")
            && a.reports.iter().all(|r| r.mug != "mug_unseen_001"),
        "a held-out mug reached the dataset"
    );
    assert_eq!(a.samples.len(), a.demos.len() * 3);
    // Dataset 2 holds both hanging sides; every goal passes the success test in its scene.
    let sides: std::collections::HashSet<_> = a.demos.iter().map(|d| d.side).collect();
    assert_eq!(sides.len(), 2);
    for s in &a.samples {
        assert_eq!(s.cloud.len(), 256);
        let mug = lib.mug(&s.mug).unwrap();
        let rack = lib.rack(&s.rack).unwrap();
        let v = lhgd_engine::scene::success::verdict(
            mug,
            &pose_from_array(s.goal).unwrap(),
            rack,
            &pose_from_array(s.rack_pose).unwrap(),
        );
        assert!(
            v.success && v.hook == Some(s.hook),
            "{} on {}: {v:?}",
            s.mug,
            s.rack
        );
        assert_eq!(s.instruction, format!("place the mug on the {} rack", s.label));
    }
    let c = generate(
        &lib,
        &DemoParams::new(2, Variant::Ds2, 43),
        3,
        &cloud,
        &ProgressBar::hidden(),
    );
    assert_ne!(a.demos, c.demos, "another seed gives other demos");
}

#[test]
fn dataset_file_round_trips_and_rejects_bad_files() {
    let lib = small_library();
    let d = generate(
        &lib,
        &DemoParams::new(1, Variant::Ds1, 5),
        1,
        &CloudOptions::default(),
        &ProgressBar::hidden(),
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dataset.lhgd");
    d.write(&path).unwrap();
    assert_eq!(Dataset::read(&path).unwrap(), d);

    let bytes = d.to_bytes();
    let p = Path::new("x.lhgd");
    assert!(matches!(
        Dataset::from_bytes(b"PNG....", p),
        Err(DatasetError::BadMagic { .. })
    ));
    let mut old = bytes.clone();
    old[8] = 9;
    assert!(matches!(
        Dataset::from_bytes(&old, p),
        Err(DatasetError::Version { found: 9, .. })
    ));
    let cut = &bytes[..bytes.len() - 100];
    let err = Dataset::from_bytes(cut, p).unwrap_err();
    assert!(
        matches!(err, DatasetError::Truncated { .. }) && err.to_string().contains("truncated"),
        "{err}"
    );
    let mut flipped = bytes.clone();
    let last = flipped.len() - 1;
    flipped[last] ^= 0xff;
    assert!(matches!(
        Dataset::from_bytes(&flipped, p),
        Err(DatasetError::Checksum { .. })
    ));
    let missing = Dataset::read(&dir.path().join("nope.lhgd"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("nope.lhgd"), "{missing}");
}

/// Every mug of the committed library that is not in the training split is
/// absent from a dataset made from the whole library, and `lhgd train`
/// refuses a dataset file that names one (however the file was made).
#[test]
fn held_out_mugs_can_reach_neither_a_dataset_nor_a_model() {
    use lhgd_engine::scene::mug::MugSplit;
    let lib = library();
    let held_out: Vec<&str> = lib
        .mugs
        .iter()
        .filter(|m| m.meta.split != MugSplit::Train)
        .map(|m| m.meta.id.as_str())
        .collect();
    assert!(
        held_out.len() >= 5,
        "the library holds held-out mugs: {held_out:?}"
    );
    let allowed = lhgd::dataset::training_mugs(&lib);
    assert!(!allowed.is_empty());
    for &m in &allowed {
        assert_eq!(lib.mugs[m].meta.split, MugSplit::Train, "{}", lib.mugs[m].meta.id);
    }
    assert_eq!(
        allowed.len() + held_out.len(),
        lib.mugs.len(),
        "every mug is either trained on or held out"
    );

    // A file that names a held-out mug (made by hand here, as an older build or
    // another asset folder could have made it) is refused before any training.
    let mut d = generate(
        &small_library(),
        &DemoParams::new(1, Variant::Ds1, 5),
        1,
        &CloudOptions::default(),
        &ProgressBar::hidden(),
    );
    d.samples[0].mug = held_out[0].to_string();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dataset.lhgd");
    d.write(&path).unwrap();
    let opts = lhgd::train::TrainOptions {
        data: vec![path],
        assets: Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets"),
        language: Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/weights/lhgd/language.json"),
        out: dir.path().join("model"),
        kind: lhgd_engine::model::ModelKind::Diffusion,
        epochs: 1,
        batch: 4,
        draws: 1,
        lr: 1e-3,
        seed: 0,
        arbitrary_fraction: 0.1,
        train_steps: 50,
        checkpoint_every: 1,
        resume: false,
        net: lhgd_engine::model::DenoiserConfig::new(),
        quiet: true,
    };
    let err = lhgd::train::train(&opts).unwrap_err().to_string();
    assert!(
        err.contains(held_out[0]) && err.contains("only training mugs may be trained on"),
        "{err}"
    );
    assert!(
        !dir.path().join("model/model.bpk").exists(),
        "nothing was trained"
    );
}
