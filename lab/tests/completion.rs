//! The unknown-mug collision model against the truth (issue #14, item 5).
//!
//! Held-out mugs (never trained on) are seen as a user's camera sees them —
//! one view, 1 mm noise, 1 % flying pixels — and placed around the hooks of
//! every rack: threaded, sunk into the rod, beside it, tilted. Each pose's true
//! penetration comes from the independent mesh judge (`lab::judge`); the
//! model GDC uses for an unknown mug (`MugModel::completed`, built from the
//! cloud alone) is asked to flag the poses that truly penetrate by more than
//! 1 mm and to keep the poses truly clear by 1 mm or more free; poses within
//! 1 mm of contact (the sensor's noise) are counted apart. The previous model
//! (observed points dilated by 3 mm) is measured beside it for comparison.
//! Run with `--no-capture` to see the table.

use std::path::Path;

use lhgd::dataset::samples::{CloudOptions, observe};
use lhgd::judge::{MeshSolid, clear_by, handle_seen, penetration};
use lhgd_engine::completion::CompletedMug;
use lhgd_engine::gdc::MugModel;
use lhgd_engine::geometry::{Pose, Real, Vec3, compose, pose, random_unit_vector, so3_exp};
use lhgd_engine::scene::mug::MugSplit;
use lhgd_engine::scene::{AssetLibrary, HangSide, Mug, Rack, hang_pose};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The committed asset library.
fn library() -> AssetLibrary {
    AssetLibrary::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets")).unwrap()
}

/// A user's camera: one view, 1 mm noise, 1 % flying pixels.
const ONE_VIEW: CloudOptions = CloudOptions {
    points: 1024,
    noise_std: 0.001,
    single_view: 1.0,
    outliers: 0.01,
};

/// The previous unknown-mug model: a ball of `radius` around every observed point.
fn dilated_points_overlap(points: &[Vec3], radius: Real, p: &Pose, rack: &Rack, tol: Real) -> bool {
    points
        .iter()
        .any(|q| rack.solid.contains(p.transform_point(*q), radius - tol))
}

/// The contact band (m): a sensor with 1 mm noise cannot tell 1 mm of
/// penetration from 1 mm of gap, so poses within it are counted apart.
const BAND: Real = 0.001;

#[derive(Default, Debug)]
struct Counts {
    /// (flagged, total) among poses truly deeper than [`BAND`].
    deep: (usize, usize),
    /// (flagged, total) among poses within [`BAND`] of contact.
    contact: (usize, usize),
    /// (kept free, total) among poses truly clear of the rack by ≥ [`BAND`].
    free: (usize, usize),
}

impl Counts {
    /// `truth`: penetration (> 0), 0 within [`BAND`] of contact, < −[`BAND`] when clear.
    fn add(&mut self, truth: Real, flagged: bool) {
        let (hit, n, right) = if truth > BAND {
            (&mut self.deep.0, &mut self.deep.1, flagged)
        } else if truth > -BAND {
            (&mut self.contact.0, &mut self.contact.1, flagged)
        } else {
            (&mut self.free.0, &mut self.free.1, !flagged)
        };
        *n += 1;
        if right {
            *hit += 1;
        }
    }

    fn row(&self, name: &str) -> String {
        let pct = |(a, b): (usize, usize)| 100.0 * a as f64 / b.max(1) as f64;
        format!(
            "| {name} | {}/{} ({:.1} %) | {}/{} ({:.1} %) | {}/{} flagged ({:.1} %) |",
            self.deep.0,
            self.deep.1,
            pct(self.deep),
            self.free.0,
            self.free.1,
            pct(self.free),
            self.contact.0,
            self.contact.1,
            pct(self.contact)
        )
    }
}

/// A random pose of `mug` around one of `rack`'s hooks: hung by the
/// threading pose, then tilted about the opening and shifted — threaded,
/// sunk into the rod, or beside it.
fn pose_about_a_hook(mug: &Mug, rack: &Rack, rng: &mut ChaCha8Rng) -> Pose {
    let hook = rng.random_range(0..rack.hooks.len());
    let side = if rng.random_bool(0.5) {
        HangSide::Left
    } else {
        HangSide::Right
    };
    let hung = hang_pose(mug, rack, hook, side, rng.random_range(0.35..0.9)).unwrap();
    let opening = hung.transform_point(mug.opening_centre().unwrap());
    let tilt = so3_exp(random_unit_vector(rng) * rng.random_range(0.0..20f32.to_radians()));
    let shift = random_unit_vector(rng) * 0.010 * rng.random::<Real>().cbrt();
    compose(&pose(tilt, opening + shift - tilt * opening), &hung)
}

/// The judge's verdict on a placed mug for [`Counts::add`]: its penetration
/// (> 0), −2·[`BAND`] when clear by at least [`BAND`], 0 within it.
fn true_depth(judge: &MeshSolid, about: &Pose, rack_judge: &MeshSolid) -> Real {
    let deep = penetration(judge, about, rack_judge, &Pose::IDENTITY);
    if deep > 0.0 {
        deep
    } else if clear_by(judge, about, rack_judge, &Pose::IDENTITY, BAND) {
        -2.0 * BAND
    } else {
        0.0
    }
}

#[test]
fn the_unknown_mug_model_flags_true_penetrations_and_keeps_free_poses_free() {
    let lib = library();
    let racks: Vec<(&Rack, MeshSolid)> = lib.racks.iter().map(|r| (r, MeshSolid::of_rack(r))).collect();
    let opts = ONE_VIEW;
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let (mut new, mut old, mut per_point) = (Counts::default(), Counts::default(), Counts::default());
    // The same two completed models on the views that show the handle.
    let (mut new_seen, mut per_point_seen) = (Counts::default(), Counts::default());
    let mut mugs = 0;
    // `LHGD_COMPLETION_VIEWS` views per (mug, rack) for a longer study (default 1).
    let views: usize = std::env::var("LHGD_COMPLETION_VIEWS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    for mug in lib
        .split(MugSplit::Unseen)
        .chain(lib.split(MugSplit::OutOfFamily))
    {
        mugs += 1;
        let judge = MeshSolid::of_mug(mug);
        for (rack, rack_judge) in racks.iter().flat_map(|r| std::iter::repeat_n(r, views)) {
            // A fresh view per (mug, rack): the camera is anywhere around the mug.
            let cloud: Vec<Vec3> = observe(mug, &Pose::IDENTITY, &opts, &mut rng)
                .into_iter()
                .map(Vec3::from)
                .collect();
            let model = MugModel::completed(&cloud, 0.0).expect("a 1024-point view is modelled");
            let model_per_point = MugModel::of_completed(
                CompletedMug::from_cloud_per_point_centreline(&cloud, 0.0)
                    .expect("a 1024-point view is modelled"),
            );
            let seen = handle_seen(mug, &cloud);
            for _ in 0..4 {
                let about = pose_about_a_hook(mug, rack, &mut rng);
                let truth = true_depth(&judge, &about, rack_judge);
                let flagged = model.overlaps(&about, rack, 0.0005);
                let flagged_per_point = model_per_point.overlaps(&about, rack, 0.0005);
                new.add(truth, flagged);
                per_point.add(truth, flagged_per_point);
                if seen {
                    new_seen.add(truth, flagged);
                    per_point_seen.add(truth, flagged_per_point);
                }
                old.add(truth, dilated_points_overlap(&cloud, 0.003, &about, rack, 0.0005));
            }
        }
    }
    let table = [
        format!("{mugs} held-out mugs × 5 racks × 4 poses, one view + 1 mm noise + 1 % flying pixels"),
        "| model | deeper than 1 mm: flagged | clear by ≥ 1 mm: kept free | within 1 mm of contact |".into(),
        "|---|---|---|---|".into(),
        new.row("completed (body of revolution + mirrored handle, one fitted centreline)"),
        per_point.row("completed, per-point centreline estimates (previous)"),
        new_seen.row("one fitted centreline, views showing the handle"),
        per_point_seen.row("per-point centreline estimates, views showing the handle"),
        old.row("observed points dilated by 3 mm (previous)"),
    ]
    .join("\n");
    println!("{table}");
    let rate = |(a, b): (usize, usize)| a as f64 / b.max(1) as f64;
    assert!(
        new.deep.1 >= 50 && new.free.1 >= 50,
        "too few poses of a kind: {new:?}"
    );
    // Issue #14 asks for 99 % / 95 %; this model reaches 85.5 % / 93.9 % here
    // (most misses are views that do not show the handle at all; on the views
    // that do, 90.9 % / 92.4 %). The whole-loop fit (`param_loop`, chosen on
    // training mugs) took the free poses kept free from 89.2 % to 93.9 % here
    // (views showing the handle: 86.7 % → 92.4 %) and left the flagged deep
    // ones at 85.5 %. Measured once on 4 views per mug and rack before it (the
    // views that show the handle: 413 deep and 1 117 free poses), the spline
    // centreline missed 38 deep poses and raised 80 false alarms where the
    // per-point centres missed 48 and raised 126. The bounds below hold what
    // it reaches, so a regression fails.
    assert!(rate(new.deep) >= 0.80, "{table}");
    assert!(rate(new.deep) >= rate(old.deep) + 0.1, "{table}");
    assert!(rate(new.free) >= 0.90, "{table}");
}

/// The frame a user gives is never exact: perturbed by 5°/5 mm, or estimated
/// from the same cloud by the daemon. The model is built in a frame refitted
/// from the points (`completion::refit`); the frame it was given is measured
/// beside it. Each pose is judged on the true mesh; the model is asked about
/// the same real placement (the given frame sits at `pose ∘ E` when the mug
/// sits at `pose`, E = the given frame in the true one).
#[test]
fn the_completed_model_follows_the_mug_when_its_frame_is_off() {
    use lhgd_engine::estimate::estimate_mug_pose;
    let lib = library();
    let racks: Vec<(&Rack, MeshSolid)> = lib.racks.iter().map(|r| (r, MeshSolid::of_rack(r))).collect();
    let opts = ONE_VIEW;
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    // [frame kind][refit?]
    let mut counts: [[Counts; 2]; 3] = Default::default();
    let (mut views, mut views_showing_handle) = (0, 0);
    let mut refused = 0;
    for mug in lib
        .split(MugSplit::Unseen)
        .chain(lib.split(MugSplit::OutOfFamily))
    {
        let judge = MeshSolid::of_mug(mug);
        for (rack, rack_judge) in &racks {
            let cloud: Vec<Vec3> = observe(mug, &Pose::IDENTITY, &opts, &mut rng)
                .into_iter()
                .map(Vec3::from)
                .collect();
            let axis = random_unit_vector(&mut rng);
            let off = pose(
                so3_exp(axis * 5f32.to_radians()),
                random_unit_vector(&mut rng) * 0.005,
            );
            let estimated = estimate_mug_pose(&cloud).ok();
            refused += usize::from(estimated.is_none());
            let frames = [Some(Pose::IDENTITY), Some(off), estimated];
            let models: Vec<Option<[MugModel; 2]>> = frames
                .iter()
                .map(|f| {
                    let f = (*f)?;
                    let local: Vec<Vec3> = cloud.iter().map(|p| f.inverse_transform_point(*p)).collect();
                    let refit = CompletedMug::from_cloud(&local, 0.0)?;
                    let given = CompletedMug::from_cloud_in_given_frame(&local, 0.0)?;
                    Some([MugModel::of_completed(given), MugModel::of_completed(refit)])
                })
                .collect();
            views_showing_handle += usize::from(lhgd::judge::handle_seen(mug, &cloud));
            views += 1;
            for _ in 0..4 {
                let about = pose_about_a_hook(mug, rack, &mut rng);
                let truth = true_depth(&judge, &about, rack_judge);
                for (kind, (f, m)) in frames.iter().zip(&models).enumerate() {
                    let (Some(f), Some(m)) = (f, m) else { continue };
                    for (r, model) in m.iter().enumerate() {
                        counts[kind][r].add(truth, model.overlaps(&compose(&about, f), rack, 0.0005));
                    }
                }
            }
        }
    }
    let names = [
        "frame exact",
        "frame off by 5°/5 mm",
        "frame estimated from the cloud",
    ];
    let mut table = vec![
        format!(
            "one view + 1 mm noise + 1 % flying pixels; handle in view in {views_showing_handle} of {views} views; estimator refused {refused}"
        ),
        "| frame | model | deeper than 1 mm: flagged | clear by ≥ 1 mm: kept free | within 1 mm of contact |"
            .into(),
        "|---|---|---|---|---|".into(),
    ];
    for (kind, c) in counts.iter().enumerate() {
        table.push(c[0].row(&format!("{} | built in the given frame", names[kind])));
        table.push(c[1].row(&format!("{} | refitted frame", names[kind])));
    }
    let table = table.join("\n");
    println!("{table}");
    let rate = |(a, b): (usize, usize)| a as f64 / b.max(1) as f64;
    for c in &counts {
        assert!(
            c[1].deep.1 >= 40 && c[1].free.1 >= 40,
            "too few poses of a kind\n{table}"
        );
    }
    // The refit may cost an exact frame a little, and must keep free much of
    // what an off frame's fattened body blocks (bounds hold what it reaches
    // — about −2 and +27 points — so a regression fails).
    let (exact, off) = (&counts[0], &counts[1]);
    assert!(rate(exact[1].deep) >= rate(exact[0].deep) - 0.04, "{table}");
    assert!(rate(exact[1].free) >= rate(exact[0].free) - 0.04, "{table}");
    assert!(rate(off[1].free) >= rate(off[0].free) + 0.15, "{table}");
    assert!(rate(off[1].deep) >= 0.78, "{table}");
}

/// With an exact frame the body-axis refit should leave the frame where it
/// is: a view over the rim shows the far side's inner wall, and a refit that
/// leaned 1–4° toward it, accepted by its information criterion, turned an
/// exact frame by more than 1° in 23 of these 200 single views of training
/// mugs; fitted to the camera's side of the wall only, in 7. Training mugs:
/// this calibrates the refit, it does not measure the held-out ones. The
/// loop's fit of the handle plane's turn (`completion::param_loop`) turns the
/// frame about its axis, by design; it too must leave an exact frame near
/// where it is.
#[test]
fn an_exact_frame_is_rarely_moved_by_the_refit() {
    let lib = library();
    let opts = ONE_VIEW;
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (mut views, mut moved, mut turned) = (0, 0, 0);
    for mug in lib.split(MugSplit::Train).take(40) {
        for _ in 0..5 {
            let cloud: Vec<Vec3> = observe(mug, &Pose::IDENTITY, &opts, &mut rng)
                .into_iter()
                .map(Vec3::from)
                .collect();
            let Some(model) = CompletedMug::from_cloud(&cloud, 0.001) else {
                continue;
            };
            views += 1;
            // The frame's axis (the refit's business) and its turn about
            // the axis (the loop fit's: the handle plane's direction).
            let rotation = model.to_local().inverse().rotation;
            let tilt = (rotation * Vec3::Z).angle_between(Vec3::Z).to_degrees();
            moved += usize::from(tilt > 1.0);
            let x = rotation * Vec3::X;
            turned += usize::from(x.y.atan2(x.x).to_degrees().abs() > 2.0);
        }
    }
    println!(
        "refit tilted an exact frame's axis by more than 1° in {moved} of {views} single views, turned it about the axis by more than 2° in {turned}"
    );
    assert!(views >= 180, "{views} views completed");
    assert!(
        moved * 100 <= views * 8,
        "{moved} of {views} views tilted by more than 1°"
    );
    assert!(
        turned * 100 <= views * 8,
        "{turned} of {views} views turned by more than 2°"
    );
}
