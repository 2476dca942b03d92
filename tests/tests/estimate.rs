//! The mug-frame estimator (DESIGN §3) on every shipped mug at random poses:
//! how far the estimated frame is from the true one.

use lhgd_engine::estimate::estimate_mug_pose;
use lhgd_engine::geometry::{Pose, Vec3, geodesic_deg, pose, random_rotation};
use lhgd_engine::scene::mug::MugSplit;
use lhgd_engine::scene::sensor::random_eye;
use lhgd_engine::scene::{AssetLibrary, Mug};
use lhgd_tests::committed_assets;
use rand::{RngExt, SeedableRng};

/// One cloud of `mug` at a random pose (returned with it): one camera's view
/// or the whole surface, 1024 points, each moved by uniform noise of up to
/// `noise` m per coordinate.
fn random_cloud(
    mug: &Mug,
    noise: f32,
    single_view: bool,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> (Pose, Vec<Vec3>) {
    let truth = pose(
        random_rotation(rng),
        Vec3::new(rng.random_range(-0.5..0.5), 0.3, 0.2),
    );
    let local: Vec<Vec3> = if single_view {
        let eye = random_eye(mug.rays.centre(), (0.4, 1.0), rng);
        mug.rays.view_points(eye, 1024, rng).unwrap()
    } else {
        mug.sample_cloud(1024, rng)
    };
    let cloud = local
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
    (truth, cloud)
}

/// Rotation (°) and translation (mm) errors of the estimate on `per_mug`
/// random poses of (up to 40 of) each mug of `split`, sorted; and how many
/// clouds it refused.
fn errors(split: MugSplit, noise: f32, single_view: bool) -> (Vec<f32>, Vec<f32>, usize) {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut rot, mut trans, mut refused) = (Vec::new(), Vec::new(), 0);
    for mug in lib.split(split).take(40) {
        for _ in 0..4 {
            let (truth, cloud) = random_cloud(mug, noise, single_view, &mut rng);
            match estimate_mug_pose(&cloud) {
                Ok(est) => {
                    rot.push(geodesic_deg(est.rotation, truth.rotation));
                    trans.push(est.translation.distance(truth.translation) * 1e3);
                }
                Err(e) => {
                    eprintln!("{} refused: {e}", mug.meta.id);
                    refused += 1;
                }
            }
        }
    }
    rot.sort_by(f32::total_cmp);
    trans.sort_by(f32::total_cmp);
    (rot, trans, refused)
}

#[test]
fn estimated_mug_frames_are_close_on_full_clouds() {
    for (split, noise) in [
        (MugSplit::Train, 0.0),
        (MugSplit::Unseen, 0.0),
        (MugSplit::Unseen, 0.001),
        (MugSplit::OutOfFamily, 0.0),
    ] {
        let (rot, trans, refused) = errors(split, noise, false);
        let n = rot.len() + refused;
        let median = |v: &[f32]| v[v.len() / 2];
        let p90 = |v: &[f32]| v[v.len() * 9 / 10];
        println!(
            "{split:?} full cloud, noise {noise}: {refused}/{n} refused; rotation median {:.2}°, p90 {:.2}°, max {:.2}°; translation median {:.2} mm",
            median(&rot),
            p90(&rot),
            rot[rot.len() - 1],
            median(&trans),
        );
        // Today's bounds on the broad family (a regression fails); the
        // generalisation issue's target is stricter (README, #14).
        assert!(refused * 10 <= n, "{split:?}: {refused}/{n} refused");
        assert!(median(&rot) < 5.0, "{split:?}: rotation errors {rot:?}");
        assert!(
            median(&trans) < 6.0,
            "{split:?}: translation errors (mm) {trans:?}"
        );
    }
}

/// The same estimator on one depth camera's view (1 mm noise): the weak spot
/// the generalisation issue (#14) measures. Printed for the README; the bounds
/// hold what it reaches (unseen: median 2.7°, 13 % beyond 20°, 7 of 96 refused,
/// origin 2.3 mm; out of family: median 2.5°), so a regression fails — the target (≤ 5 %
/// beyond 20°) is not met yet. The origin's bound holds the axis refit of
/// steps 5–6 (5.9 mm without it), the out-of-family median the handle
/// direction found again about it (12.3° without).
#[test]
fn estimated_mug_frames_on_single_views_are_measured() {
    for split in [MugSplit::Unseen, MugSplit::OutOfFamily] {
        let (rot, trans, refused) = errors(split, 0.001, true);
        let n = rot.len() + refused;
        let median = |v: &[f32]| v[v.len() / 2];
        let beyond = rot.iter().filter(|&&r| r > 20.0).count();
        println!(
            "{split:?} single view: {refused}/{n} refused; of the rest rotation median {:.1}°, {} ({:.0} %) beyond 20°; translation median {:.1} mm",
            median(&rot),
            beyond,
            100.0 * beyond as f32 / rot.len() as f32,
            median(&trans),
        );
        assert!(!rot.is_empty(), "{split:?}: every single view refused");
        if split == MugSplit::OutOfFamily {
            assert!(median(&rot) < 6.0, "{split:?}: rotation errors {rot:?}");
        }
        if split == MugSplit::Unseen {
            assert!(median(&rot) < 5.0, "{split:?}: rotation errors {rot:?}");
            assert!(median(&trans) < 4.0, "{split:?}: origin errors (mm) {trans:?}");
            assert!(beyond * 5 <= rot.len(), "{split:?}: {beyond} beyond 20°");
            assert!(refused * 5 <= n, "{split:?}: {refused}/{n} refused");
        }
    }
}

/// Up and down the wrong way round on one depth camera's view of training
/// mugs (calibration, not the held-out measurement above): the axis's sign
/// is decided again about the refitted axis (`estimate`, step 7). Read about
/// the first circle fit alone it came out flipped in 38 of 342 views of this
/// set; about the refitted axis in 20 of 342, nearly all within 15° of level,
/// which show neither the bottom nor the inside (22 of 351 once the plane test
/// answered more views).
#[test]
fn up_and_down_are_rarely_swapped_on_single_views() {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut estimated, mut flipped) = (0, 0);
    for mug in lib.split(MugSplit::Train).take(200) {
        for _ in 0..2 {
            let (truth, cloud) = random_cloud(mug, 0.001, true, &mut rng);
            if let Ok(est) = estimate_mug_pose(&cloud) {
                estimated += 1;
                let axis_error = (est.rotation * Vec3::Z).angle_between(truth.rotation * Vec3::Z);
                flipped += usize::from(axis_error.to_degrees() > 150.0);
            }
        }
    }
    println!("training mugs, one view: up and down swapped in {flipped} of {estimated} estimates");
    assert!(estimated >= 300, "{estimated} of 400 views estimated");
    assert!(flipped * 100 <= estimated * 8, "{flipped} of {estimated} flipped");
}
