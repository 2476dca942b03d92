//! The committed assets: they load, every mug hangs on every hook, a user's
//! OBJ imports with its handle open, and bad files give errors that name the
//! file and the fix.

use std::path::Path;

use lhgd_engine::geometry::{Pose, Vec3, compose, pose, so3_exp};
use lhgd_engine::scene::asset::UserMugOptions;
use lhgd_engine::scene::mug::MugSplit;
use lhgd_engine::scene::success::{OVERLAP_TOL, verdict};
use lhgd_engine::scene::{AssetLibrary, HangSide, Mug, SceneError, hang_pose};
use lhgd_tests::committed_assets;

fn library() -> AssetLibrary {
    AssetLibrary::load(&committed_assets()).expect("committed assets load")
}

#[test]
fn committed_assets_have_the_papers_split() {
    let lib = library();
    assert_eq!(lib.split(MugSplit::Train).count(), 10);
    assert_eq!(lib.split(MugSplit::Unseen).count(), 5);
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
            o.clearance > 0.0075,
            "{}: opening clearance {} m",
            m.meta.id,
            o.clearance
        );
    }
    // The unseen region is disjoint from the training one in radius.
    let max_train = lib
        .split(MugSplit::Train)
        .map(|m| m.meta.params.as_ref().unwrap().radius)
        .fold(0.0, f32::max);
    let min_unseen = lib
        .split(MugSplit::Unseen)
        .map(|m| m.meta.params.as_ref().unwrap().radius)
        .fold(1.0, f32::min);
    assert!(
        max_train < min_unseen,
        "train radius up to {max_train}, unseen from {min_unseen}"
    );
}

#[test]
fn loaded_assets_equal_freshly_generated_ones() {
    let lib = library();
    let fresh = AssetLibrary::generate(lib.seed, 10, 5).unwrap();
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
}

#[test]
fn every_mug_hangs_on_every_hook_from_disk() {
    let lib = library();
    let rack_pose = pose(so3_exp(Vec3::new(0.0, 0.0, -2.1)), Vec3::new(-0.3, 0.5, 0.7));
    let mut checked = 0;
    for mug in &lib.mugs {
        for rack in &lib.racks {
            for hook in 0..rack.hooks.len() {
                for side in [HangSide::Left, HangSide::Right] {
                    let local = hang_pose(mug, rack, hook, side, 0.6).unwrap();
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
    assert_eq!(checked, 15 * 5 * 2 * 2);
}

#[test]
fn user_obj_mug_imports_with_its_handle_open() {
    let lib = library();
    let src = lib.mug("mug_train_000").unwrap();
    let obj = committed_assets().join("mugs/mug_train_000.obj");
    let loop_pts: Vec<Vec3> = src
        .meta
        .handle_loop
        .iter()
        .map(|p| Vec3::new(p[0], p[1], p[2]))
        .collect();
    let opts = UserMugOptions {
        id: "my_mug".into(),
        handle_loop: Some(loop_pts),
        ..Default::default()
    };
    let user = Mug::from_user_obj(&obj, &opts).expect("import");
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
    // And its volume agrees with the exact decomposition within 15 %.
    let (a, b) = (user.voxels.volume(), src.voxels.volume());
    assert!((a - b).abs() / b < 0.15, "VHACD volume {a} vs exact {b}");
    // Without a loop the mug still loads; it just cannot be threaded.
    let bare = Mug::from_user_obj(&obj, &UserMugOptions::default()).unwrap();
    assert!(bare.handle.is_none() && bare.opening_centre().is_none());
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
    // The same file as a user's mug is rejected the same way.
    let user = Mug::from_user_obj(&obj, &UserMugOptions::default()).unwrap_err();
    assert!(matches!(user, SceneError::NotWatertight { .. }), "{user:?}");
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
