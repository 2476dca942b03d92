//! The committed assets: they load, every mug hangs on every hook, a user's
//! OBJ imports with its handle open, and bad files give errors that name the
//! file and the fix.

use std::path::Path;

use lhgd_engine::geometry::{Pose, Vec3, compose, pose, so3_exp};
use lhgd_engine::scene::import::{ImportOptions, import_mug};
use lhgd_engine::scene::mug::MugSplit;
use lhgd_engine::scene::rack_family::RackSplit;
use lhgd_engine::scene::success::{OVERLAP_TOL, verdict};
use lhgd_engine::scene::{AssetLibrary, HangSide, Mug, SceneError, hang_pose};
use lhgd_tests::committed_assets;

fn library() -> AssetLibrary {
    AssetLibrary::load(&committed_assets()).expect("committed assets load")
}

#[test]
fn committed_assets_have_a_broad_family_and_held_out_splits() {
    use lhgd_engine::scene::library::{
        DEFAULT_OUT_OF_FAMILY_MUGS, DEFAULT_TRAIN_MUGS, DEFAULT_UNSEEN_MUGS, MIN_OPENING,
    };
    use lhgd_engine::scene::mug::MugRegion;
    let lib = library();
    const { assert!(DEFAULT_TRAIN_MUGS >= 200 && DEFAULT_UNSEEN_MUGS >= 20 && DEFAULT_OUT_OF_FAMILY_MUGS >= 5) };
    assert_eq!(lib.split(MugSplit::Train).count(), DEFAULT_TRAIN_MUGS);
    assert_eq!(lib.split(MugSplit::Unseen).count(), DEFAULT_UNSEEN_MUGS);
    assert_eq!(
        lib.split(MugSplit::OutOfFamily).count(),
        DEFAULT_OUT_OF_FAMILY_MUGS
    );
    let labels: Vec<Vec<&str>> = lib
        .racks
        .iter()
        .map(|r| r.hooks.iter().map(|h| h.label.as_str()).collect())
        .collect();
    assert_eq!(
        labels,
        vec![
            vec!["longer", "shorter"],
            vec!["higher", "lower"],
            vec!["horizontal", "tilted"],
            vec!["rectangular", "cylindrical"],
            vec!["curved", "straight"],
        ]
    );
    for m in &lib.mugs {
        assert!(
            m.mesh.closure().is_watertight(),
            "{} is not watertight",
            m.meta.id
        );
        let o = m.meta.handle_opening.expect("procedural mugs have an opening");
        // Every handle must admit the thickest rod (the 12×8 mm bar: 7.2 mm bounding radius).
        assert!(
            o.clearance >= MIN_OPENING,
            "{}: opening clearance {} m",
            m.meta.id,
            o.clearance
        );
        let p = m.meta.params.as_ref().unwrap();
        let in_family = MugRegion::FAMILY.contains_body(p);
        match m.meta.split {
            MugSplit::Train | MugSplit::Unseen => assert!(in_family, "{}: {p:?}", m.meta.id),
            MugSplit::OutOfFamily => assert!(!in_family, "{} is inside the family: {p:?}", m.meta.id),
            MugSplit::User => unreachable!("no user mugs are committed"),
        }
    }
    // The family is broad: the training mugs span most of its ranges, handles
    // low on the body as well as near the rim, openings narrow and wide.
    let train: Vec<_> = lib
        .split(MugSplit::Train)
        .map(|m| (m.meta.params.clone().unwrap(), m.meta.handle_opening.unwrap()))
        .collect();
    let span = |f: &dyn Fn(
        &(
            lhgd_engine::scene::mug::MugParams,
            lhgd_engine::scene::asset::HandleOpening,
        ),
    ) -> f32| {
        let v: Vec<f32> = train.iter().map(f).collect();
        (
            v.iter().copied().fold(f32::INFINITY, f32::min),
            v.iter().copied().fold(f32::NEG_INFINITY, f32::max),
        )
    };
    let (r0, r1) = span(&|(p, _)| p.radius);
    let (h0, h1) = span(&|(p, _)| p.height);
    let (z0, z1) = span(&|(_, o)| o.centre[2]);
    let (c0, c1) = span(&|(_, o)| o.clearance);
    assert!(r0 < 0.031 && r1 > 0.052, "radius {r0}..{r1}");
    assert!(h0 < 0.070 && h1 > 0.140, "height {h0}..{h1}");
    // The lowest opening sits one clearance plus a tube above the floor (≈ 2.5 cm).
    assert!(z0 < 0.030 && z1 > 0.100, "opening height {z0}..{z1}");
    assert!(c0 < 0.009 && c1 > 0.013, "opening clearance {c0}..{c1}");
}

#[test]
fn loaded_assets_equal_freshly_generated_ones() {
    let lib = library();
    let fresh = AssetLibrary::generate(
        lib.seed,
        lib.split(MugSplit::Train).count(),
        lib.split(MugSplit::Unseen).count(),
        lib.split(MugSplit::OutOfFamily).count(),
    )
    .unwrap();
    assert_eq!(fresh.mugs.len(), lib.mugs.len());
    for (a, b) in lib.mugs.iter().zip(&fresh.mugs) {
        assert_eq!(a.meta, b.meta, "{}", a.meta.id);
        // The OBJ reader renumbers vertices; the geometry is what must agree.
        assert_eq!(a.mesh.triangles.len(), b.mesh.triangles.len(), "{}", a.meta.id);
        assert_eq!(a.mesh.bounds(), b.mesh.bounds(), "{}", a.meta.id);
        assert!(
            (a.mesh.signed_volume() - b.mesh.signed_volume()).abs() < 1e-9,
            "{}",
            a.meta.id
        );
        assert_eq!(a.voxels, b.voxels, "{}", a.meta.id);
    }
    for (a, b) in lib.racks.iter().zip(&fresh.racks) {
        assert_eq!(a.meta, b.meta, "{}", a.meta.id);
    }
    // The rack family, split by split, from the same seed.
    let count = |s: RackSplit| lib.family.iter().filter(|e| e.split == s).count();
    let fresh = fresh
        .with_family(
            count(RackSplit::Train),
            count(RackSplit::Unseen),
            count(RackSplit::OutOfFamily),
        )
        .unwrap();
    let all = [RackSplit::Train, RackSplit::Unseen, RackSplit::OutOfFamily];
    let (loaded, made) = (lib.load_family(&all).unwrap(), fresh.load_family(&all).unwrap());
    assert_eq!(loaded.len(), made.len());
    for (a, b) in loaded.iter().zip(&made) {
        assert_eq!(a.meta, b.meta, "{}", a.meta.id);
        assert_eq!(a.voxels, b.voxels, "{}", a.meta.id);
    }
}

#[test]
fn committed_rack_family_has_held_out_racks_and_every_kind_of_hook() {
    use lhgd_engine::scene::rack::Mount;
    let lib = library();
    let count = |s: RackSplit| lib.family.iter().filter(|e| e.split == s).count();
    assert!(count(RackSplit::Train) >= 100, "{}", count(RackSplit::Train));
    assert!(count(RackSplit::Unseen) >= 10, "{}", count(RackSplit::Unseen));
    assert!(
        count(RackSplit::OutOfFamily) >= 3,
        "{}",
        count(RackSplit::OutOfFamily)
    );
    // The paper's racks are not part of the family, and no id is in two splits.
    for r in &lib.racks {
        assert_eq!(r.meta.split, RackSplit::Paper);
        assert!(lib.family.iter().all(|e| e.id != r.meta.id));
    }
    let ids: std::collections::HashSet<_> = lib.family.iter().map(|e| &e.id).collect();
    assert_eq!(ids.len(), lib.family.len());
    let train = lib.load_family(&[RackSplit::Train]).unwrap();
    let hooks: Vec<_> = train
        .iter()
        .filter_map(|r| r.meta.params.as_ref())
        .flat_map(|p| &p.hooks)
        .collect();
    for m in [Mount::Plate, Mount::Disc, Mount::Wall] {
        assert!(
            train
                .iter()
                .any(|r| r.meta.params.as_ref().is_some_and(|p| p.mount == m)),
            "{m:?}"
        );
    }
    for n in 1..=4 {
        assert!(train.iter().any(|r| r.hooks.len() == n), "{n} hooks");
    }
    assert!(hooks.iter().any(|h| h.tip_deg > 0.0), "J tips");
    assert!(hooks.iter().any(|h| h.bend_deg > 0.0), "curved");
    assert!(hooks.iter().any(|h| h.tilt_deg > 25.0), "tilted");
    assert!(
        hooks
            .iter()
            .any(|h| matches!(h.section, lhgd_engine::scene::rack::Section::Rect { .. }))
    );
    let lengths: Vec<f32> = hooks.iter().map(|h| h.length).collect();
    assert!(lengths.iter().cloned().fold(1.0, f32::min) < 0.09);
    assert!(lengths.iter().cloned().fold(0.0, f32::max) > 0.19);
}

#[test]
fn every_mug_hangs_on_every_hook_from_disk() {
    let lib = library();
    let rack_pose = pose(so3_exp(Vec3::new(0.0, 0.0, -2.1)), Vec3::new(-0.3, 0.5, 0.7));
    let mut checked = 0;
    for mug in &lib.mugs {
        for rack in &lib.racks {
            for hook in 0..rack.hooks.len() {
                // Far enough along the rod that a wide body clears the post
                // (the rule of the dataset's threaded starts).
                let p = mug.meta.params.as_ref().unwrap();
                let clear = (p.radius.max(p.top_radius()) + 0.008) / rack.hooks[hook].length();
                let s = clear.clamp(0.6, 0.9);
                for side in [HangSide::Left, HangSide::Right] {
                    let local = hang_pose(mug, rack, hook, side, s).unwrap();
                    let v = verdict(mug, &compose(&rack_pose, &local), rack, &rack_pose);
                    assert!(
                        v.success && v.hook == Some(hook),
                        "{} on {}/{} ({side:?}): {v:?}",
                        mug.meta.id,
                        rack.meta.id,
                        rack.hooks[hook].label
                    );
                    checked += 1;
                }
            }
        }
    }
    assert_eq!(checked, lib.mugs.len() * 5 * 2 * 2);
}

#[test]
fn a_user_mesh_imports_with_its_handle_open() {
    let lib = library();
    let src = lib.mug("mug_train_000").unwrap();
    let obj = committed_assets().join("mugs/mug_train_000.obj");
    // The handle loop and the opening are found from the mesh alone.
    let user = import_mug(&obj, &ImportOptions::new("my_mug"))
        .expect("import")
        .mug;
    assert_eq!(user.meta.split, MugSplit::User);
    assert!(
        user.solid.parts.len() > 4,
        "VHACD gave {} parts",
        user.solid.parts.len()
    );
    // The decomposition must keep the handle opening open: a hook threaded through it
    // (the same hand-built pose as for the procedural solid) does not touch the mug.
    let rack = lib.rack("rack_height").unwrap();
    let p = hang_pose(&user, rack, 0, HangSide::Left, 0.6).unwrap();
    let v = verdict(&user, &p, rack, &Pose::IDENTITY);
    assert!(v.hook == Some(0), "{v:?}");
    assert!(
        v.penetration <= OVERLAP_TOL,
        "VHACD closed the handle: penetration {} m",
        v.penetration
    );
    // And its volume agrees with the exact decomposition within 30 %: VHACD's
    // hulls bridge part of the concave cup (its voxel grid also follows the
    // re-estimated frame, so the excess moves by several percent with a
    // tenth of a degree). The cup's inside is never where a hook goes; that
    // the decomposition leaves every verdict unchanged is checked by
    // lab/tests/import.rs on 120 placements per mug.
    let (a, b) = (user.voxels.volume(), src.voxels.volume());
    assert!(a >= 0.95 * b && a <= 1.3 * b, "VHACD volume {a} vs exact {b}");
}

fn copy_mug(dir: &Path, id: &str) {
    std::fs::create_dir_all(dir).unwrap();
    for ext in ["obj", "json"] {
        std::fs::copy(
            committed_assets().join(format!("mugs/{id}.{ext}")),
            dir.join(format!("{id}.{ext}")),
        )
        .unwrap();
    }
}

#[test]
fn missing_obj_names_the_file_and_the_fix() {
    let dir = tempfile::tempdir().unwrap();
    copy_mug(dir.path(), "mug_train_001");
    std::fs::remove_file(dir.path().join("mug_train_001.obj")).unwrap();
    let err = Mug::load(&dir.path().join("mug_train_001.json")).unwrap_err();
    assert!(matches!(err, SceneError::MissingFile { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("mug_train_001.obj") && msg.contains("lhgd assets"),
        "{msg}"
    );
}

#[test]
fn non_watertight_obj_is_rejected_with_counts() {
    let dir = tempfile::tempdir().unwrap();
    copy_mug(dir.path(), "mug_train_002");
    let obj = dir.path().join("mug_train_002.obj");
    let text = std::fs::read_to_string(&obj).unwrap();
    // Drop the first face: three edges lose their twin.
    let first_face = text.find("\nf ").unwrap() + 1;
    let end = first_face + text[first_face..].find('\n').unwrap() + 1;
    std::fs::write(&obj, format!("{}{}", &text[..first_face], &text[end..])).unwrap();
    let err = Mug::load(&dir.path().join("mug_train_002.json")).unwrap_err();
    match &err {
        SceneError::NotWatertight { open_edges, .. } => assert_eq!(*open_edges, 3),
        other => panic!("expected NotWatertight, got {other:?}"),
    }
    assert!(err.to_string().contains("mug_train_002.obj"));
    // Imported as a user's mug, the one-face hole is closed and reported.
    let user = import_mug(&obj, &ImportOptions::new("holed")).unwrap();
    assert!(
        user.report.iter().any(|l| l.contains("closed a hole of 3 edges")),
        "{:#?}",
        user.report
    );
}

#[test]
fn json_with_a_missing_field_names_the_field_and_file() {
    let dir = tempfile::tempdir().unwrap();
    copy_mug(dir.path(), "mug_train_003");
    let json = dir.path().join("mug_train_003.json");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("mass");
    std::fs::write(&json, serde_json::to_string(&v).unwrap()).unwrap();
    let msg = Mug::load(&json).unwrap_err().to_string();
    assert!(
        msg.contains("missing field `mass`") && msg.contains("mug_train_003.json"),
        "{msg}"
    );

    v["format"] = serde_json::json!(99);
    std::fs::write(&json, serde_json::to_string(&v).unwrap()).unwrap();
    let err = Mug::load(&json).unwrap_err();
    assert!(matches!(err, SceneError::Format { found: 99, .. }), "{err:?}");
}

#[test]
fn unknown_ids_list_the_valid_ones() {
    let lib = library();
    let msg = lib.rack("rack_colour").unwrap_err().to_string();
    assert!(
        msg.contains("unknown rack `rack_colour`") && msg.contains("rack_height"),
        "{msg}"
    );
    let msg = lib.mug("mug_train_999").unwrap_err().to_string();
    assert!(msg.contains("mug_unseen_004"), "{msg}");
    let err = AssetLibrary::load(Path::new("/nonexistent/assets"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("index.json") && err.contains("lhgd assets"), "{err}");
}

/// parry 0.31's GJK/EPA `contact` reports a 6.8 mm penetration between this
/// square-handle segment and the tilted rod although they are ~1.7 cm apart;
/// the separating-axis test must call it apart (see scene::solid).
#[test]
fn sat_rejects_a_false_contact() {
    use lhgd_engine::scene::solid::sat_depth;
    let lib = library();
    let mug = lib.mug("mug_train_002").unwrap();
    let rack = lib.rack("rack_tilt").unwrap();
    let p = hang_pose(mug, rack, 1, HangSide::Right, 0.6).unwrap();
    let (a, b) = (&mug.solid.parts[44], &rack.solid.parts[12]);
    let d = sat_depth(a, &p, b, &Pose::IDENTITY);
    let parry_distance = parry3d::query::distance(&p, &a.hull, &Pose::IDENTITY, &b.hull)
        .unwrap()
        .distance;
    assert!(d < 0.0, "SAT says depth {d}");
    assert!(parry_distance > 0.01, "parry distance {parry_distance}");
    assert!(mug.solid.penetration(&p, &rack.solid, &Pose::IDENTITY).is_none());
}
