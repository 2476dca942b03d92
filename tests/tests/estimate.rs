//! The mug-frame estimator (DESIGN §3) on every shipped mug at random poses:
//! how far the estimated frame is from the true one.

use lhgd_engine::estimate::estimate_mug_pose;
use lhgd_engine::geometry::{Vec3, geodesic_deg, pose, random_rotation};
use lhgd_engine::scene::AssetLibrary;
use lhgd_engine::scene::mug::MugSplit;
use lhgd_tests::committed_assets;
use rand::{RngExt, SeedableRng};

fn errors(split: MugSplit, noise: f32) -> (Vec<f32>, Vec<f32>) {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut rot, mut trans) = (Vec::new(), Vec::new());
    for mug in lib.split(split) {
        for _ in 0..6 {
            let truth = pose(
                random_rotation(&mut rng),
                Vec3::new(rng.random_range(-0.5..0.5), 0.3, 0.2),
            );
            let cloud: Vec<Vec3> = mug
                .sample_cloud(1024, &mut rng)
                .into_iter()
                .map(|p| {
                    let n = Vec3::new(
                        rng.random_range(-noise..=noise),
                        rng.random_range(-noise..=noise),
                        rng.random_range(-noise..=noise),
                    );
                    truth.transform_point(p + n)
                })
                .collect();
            let est = estimate_mug_pose(&cloud).unwrap_or_else(|e| panic!("{}: {e}", mug.meta.id));
            rot.push(geodesic_deg(est.rotation, truth.rotation));
            trans.push(est.translation.distance(truth.translation) * 1e3);
        }
    }
    rot.sort_by(f32::total_cmp);
    trans.sort_by(f32::total_cmp);
    (rot, trans)
}

#[test]
fn estimated_mug_frames_are_close_on_seen_and_unseen_mugs() {
    for (split, noise) in [
        (MugSplit::Train, 0.0),
        (MugSplit::Unseen, 0.0),
        (MugSplit::Unseen, 0.001),
    ] {
        let (rot, trans) = errors(split, noise);
        let median = |v: &[f32]| v[v.len() / 2];
        println!(
            "{split:?} noise {noise}: rotation median {:.2}° max {:.2}°, translation median {:.2} mm max {:.2} mm",
            median(&rot),
            rot[rot.len() - 1],
            median(&trans),
            trans[trans.len() - 1]
        );
        assert!(
            median(&rot) < 5.0 && rot[rot.len() - 1] < 20.0,
            "{split:?}: rotation errors {rot:?}"
        );
        assert!(
            median(&trans) < 5.0,
            "{split:?}: translation errors (mm) {trans:?}"
        );
    }
}
