//! `lhgd mug import` on the meshes people really have, made here from the
//! held-out procedural mugs in awkward forms: millimetres or centimetres, y-up,
//! turned and moved anywhere, STL, an open rim, overlapping body and handle
//! shells (every procedural mug is one). Each import must land in the mug's
//! own frame (≤ 1 mm, ≤ 1°) and give the same success verdicts as the
//! original; each form it cannot repair must fail with a message naming it.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use lhgd_engine::geometry::{Pose, Rot, Vec3, compose, geodesic_deg, inverse, pose, random_rotation};
use lhgd_engine::scene::import::{ImportError, ImportOptions, Units, UpAxis, import_mug};
use lhgd_engine::scene::mesh::TriMesh;
use lhgd_engine::scene::mug::MugSplit;
use lhgd_engine::scene::success::verdict;
use lhgd_engine::scene::{AssetLibrary, HangSide, Mug, hang_pose};
use lhgd_tests::committed_assets;
use rand::{RngExt, SeedableRng};

/// How a test writes a mesh.
#[derive(Debug, Clone, Copy)]
struct Form {
    /// File units per metre.
    per_metre: f32,
    y_up: bool,
    stl: bool,
    open_rim: bool,
}

/// ASCII STL: shared vertices are repeated per facet, as exporters write them.
fn stl_text(mesh: &TriMesh) -> String {
    let mut s = String::from("solid mug\n");
    for t in &mesh.triangles {
        s.push_str(" facet normal 0 0 0\n  outer loop\n");
        for &i in t {
            let v = mesh.vertices[i as usize];
            let _ = writeln!(s, "   vertex {} {} {}", v.x, v.y, v.z);
        }
        s.push_str("  endloop\n endfacet\n");
    }
    s.push_str("endsolid mug\n");
    s
}

/// The rim's faces (all three corners at the mug's top) removed: the outer
/// and inner walls end in two open loops, as in a mesh exported without them.
fn without_rim(mesh: &TriMesh) -> TriMesh {
    let top = mesh
        .vertices
        .iter()
        .map(|v| v.z)
        .fold(f32::NEG_INFINITY, f32::max);
    let at_top = |i: u32| (mesh.vertices[i as usize].z - top).abs() < 1e-6;
    TriMesh {
        vertices: mesh.vertices.clone(),
        triangles: mesh
            .triangles
            .iter()
            .copied()
            .filter(|t| !t.iter().all(|&i| at_top(i)))
            .collect(),
    }
}

/// Write `mug` placed at `placed` (metres) in `form`; returns the file.
fn write(mug: &Mug, placed: &Pose, form: Form, dir: &Path, name: &str) -> PathBuf {
    let base = if form.open_rim {
        without_rim(&mug.mesh)
    } else {
        mug.mesh.clone()
    };
    // A y-up file holds z-up coordinates turned −90° about x (z → y).
    let up = if form.y_up {
        Rot::from_rotation_x(-std::f32::consts::FRAC_PI_2)
    } else {
        Rot::IDENTITY
    };
    let file = TriMesh {
        vertices: base
            .vertices
            .iter()
            .map(|&v| up * placed.transform_point(v) * form.per_metre)
            .collect(),
        triangles: base.triangles.clone(),
    };
    let path = dir.join(format!("{name}.{}", if form.stl { "stl" } else { "obj" }));
    let text = if form.stl {
        stl_text(&file)
    } else {
        file.to_obj("a user's mug")
    };
    std::fs::write(&path, text).unwrap();
    path
}

/// Success verdicts of the same physical placements of two models of a mug:
/// hanging on each hook (both sides, two places along the rod), the same
/// raised 30 mm (the rod in the body), and moved 10 cm off (apart).
fn verdicts(
    lib: &AssetLibrary,
    mug: &Mug,
    to_other: Option<(&Mug, &Pose)>,
) -> Vec<(bool, Option<usize>, f32)> {
    let mut out = Vec::new();
    let rack_pose = Pose::IDENTITY;
    for rack in &lib.racks {
        for hook in 0..rack.hooks.len() {
            for side in [HangSide::Left, HangSide::Right] {
                for s in [0.45, 0.75] {
                    let Some(p) = hang_pose(mug, rack, hook, side, s) else {
                        continue;
                    };
                    for shift in [Vec3::ZERO, Vec3::new(0.0, 0.0, 0.03), Vec3::new(0.1, 0.0, 0.0)] {
                        let placed = pose(Rot::IDENTITY, shift) * p;
                        let v = match to_other {
                            None => verdict(mug, &placed, rack, &rack_pose),
                            // The imported model of the same mug, at the same
                            // place: its frame is `orig_to_imp` of the original's.
                            Some((other, orig_to_imp)) => {
                                verdict(other, &compose(&placed, &inverse(orig_to_imp)), rack, &rack_pose)
                            }
                        };
                        out.push((v.success, v.hook, v.penetration));
                    }
                }
            }
        }
    }
    out
}

#[test]
fn awkward_meshes_of_held_out_mugs_import_to_their_own_frame_and_verdicts() {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let forms = [
        Form {
            per_metre: 1000.0,
            y_up: true,
            stl: false,
            open_rim: false,
        },
        Form {
            per_metre: 100.0,
            y_up: false,
            stl: true,
            open_rim: false,
        },
        Form {
            per_metre: 1.0,
            y_up: false,
            stl: false,
            open_rim: true,
        },
        Form {
            per_metre: 1000.0,
            y_up: true,
            stl: true,
            open_rim: true,
        },
    ];
    let mugs: Vec<&Mug> = lib
        .split(MugSplit::Unseen)
        .take(4)
        .chain(lib.split(MugSplit::OutOfFamily).take(2))
        .collect();
    let mut worst = (0.0f32, 0.0f32);
    for (k, mug) in mugs.iter().enumerate() {
        let form = forms[k % forms.len()];
        // Anywhere: turned about every axis (the handle pointing anywhere),
        // moved up to 20 cm.
        let placed = pose(
            random_rotation(&mut rng),
            Vec3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
            ),
        );
        let path = write(mug, &placed, form, dir.path(), &mug.meta.id);
        // A coarser decomposition than the default keeps the test quick; the
        // verdicts must agree even so.
        let opts = ImportOptions {
            vhacd_resolution: 64,
            ..ImportOptions::new(&format!("imported_{k}"))
        };
        let imported = import_mug(&path, &opts).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        // The file's point `f` is `placed(v)·per_metre` (turned for y-up); the
        // import maps it to `file_to_mug(scale·f)`: composed, the original's
        // frame to the imported one's.
        assert!(
            (imported.scale * form.per_metre - 1.0).abs() < 1e-6,
            "{:?}",
            imported.report
        );
        let up = if form.y_up {
            pose(Rot::from_rotation_x(-std::f32::consts::FRAC_PI_2), Vec3::ZERO)
        } else {
            Pose::IDENTITY
        };
        let orig_to_imp = compose(&imported.file_to_mug, &compose(&up, &placed));
        let deg = geodesic_deg(orig_to_imp.rotation, Rot::IDENTITY);
        let mm = orig_to_imp.translation.length() * 1000.0;
        worst = (worst.0.max(deg), worst.1.max(mm));
        assert!(
            deg <= 1.0 && mm <= 1.0,
            "{} as {form:?}: frame off by {deg:.2}°, {mm:.2} mm\n{:#?}",
            mug.meta.id,
            imported.report
        );
        if form.open_rim {
            assert!(
                imported.report.iter().any(|l| l.contains("open rim")),
                "the repair is reported: {:#?}",
                imported.report
            );
        }
        // Same verdicts, same hooks, for the same physical placements.
        let a = verdicts(&lib, mug, None);
        let b = verdicts(&lib, mug, Some((&imported.mug, &orig_to_imp)));
        // The success verdict, and the hook of a success (a failed placement
        // may cross the two loops differently inside the tube's material).
        let same = |x: &(bool, Option<usize>, f32), y: &(bool, Option<usize>, f32)| {
            x.0 == y.0 && (!x.0 || x.1 == y.1)
        };
        let agree = a.iter().zip(&b).filter(|(x, y)| same(x, y)).count();
        for (x, y) in a.iter().zip(&b) {
            if !same(x, y) {
                eprintln!("{}: original {x:?}, imported {y:?}", mug.meta.id);
            }
        }
        assert!(
            a.iter().any(|v| v.0) && a.iter().any(|v| !v.0),
            "the placements test both verdicts"
        );
        assert_eq!(
            agree,
            a.len(),
            "{} as {form:?}: {agree}/{} verdicts agree",
            mug.meta.id,
            a.len()
        );
        // And it loads back from its files as any mug does.
        let files = imported.mug.write(dir.path()).unwrap();
        let back = Mug::load(&files[1]).unwrap();
        assert_eq!(back.meta, imported.mug.meta);
    }
    eprintln!(
        "worst frame error over {} imports: {:.3}° / {:.3} mm",
        mugs.len(),
        worst.0,
        worst.1
    );
}

#[test]
fn meshes_that_cannot_be_repaired_fail_with_what_and_where() {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let mug = lib.split(MugSplit::Unseen).next().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let expect = |path: &Path, opts: &ImportOptions, wanted: &[&str]| {
        let err = import_mug(path, opts)
            .err()
            .unwrap_or_else(|| panic!("{} imported", path.display()));
        let msg = err.to_string();
        for w in wanted {
            assert!(msg.contains(w), "{msg:?} lacks {w:?}");
        }
        assert!(msg.contains(&*path.to_string_lossy()), "{msg:?} names the file");
        err
    };
    let opts = ImportOptions::new("x");
    // No handle: the body shell alone.
    let shells = mug.mesh.shells();
    let body = shells
        .iter()
        .find(|s| s.bounds().0.x < 0.0)
        .expect("the body straddles the axis");
    let p = dir.path().join("no_handle.obj");
    std::fs::write(&p, body.to_obj("no handle")).unwrap();
    let e = expect(&p, &opts, &["no handle"]);
    assert!(matches!(e, ImportError::NoHandle { .. }), "{e:?}");
    // One hole is closed with a fan and reported; three holes far apart in
    // the body are not holes the importer knows how to close.
    let handle = shells
        .iter()
        .find(|s| s.bounds().0.x >= 0.0)
        .expect("a handle shell");
    let holed = |remove: &[usize]| {
        let mut m = body.clone();
        let mut sorted = remove.to_vec();
        sorted.sort_unstable_by(|a, b| b.cmp(a));
        for k in sorted {
            m.triangles.remove(k);
        }
        m.append(handle);
        m
    };
    let n = body.triangles.len();
    let p = dir.path().join("one_hole.obj");
    std::fs::write(&p, holed(&[n / 3]).to_obj("one hole")).unwrap();
    let fixed = import_mug(&p, &opts).unwrap();
    assert!(
        fixed
            .report
            .iter()
            .any(|l| l.contains("closed a hole of 3 edges")),
        "{:#?}",
        fixed.report
    );
    let p = dir.path().join("holes.obj");
    std::fs::write(&p, holed(&[n / 7, n / 3, n / 2]).to_obj("holes")).unwrap();
    expect(&p, &opts, &["is open", "3 holes", "Fill Holes"]);
    // A mug the size of a house, and one the size of a grain of sand.
    for (name, k) in [("house", 1.0e5), ("sand", 0.001)] {
        let big = TriMesh {
            vertices: mug.mesh.vertices.iter().map(|&v| v * k).collect(),
            triangles: mug.mesh.triangles.clone(),
        };
        let p = dir.path().join(format!("{name}.obj"));
        std::fs::write(&p, big.to_obj(name)).unwrap();
        expect(&p, &opts, &["largest extent", "no unit makes that a mug"]);
    }
    // Units given that make it absurd.
    let p = dir.path().join("metres.obj");
    std::fs::write(&p, mug.mesh.to_obj("m")).unwrap();
    expect(
        &p,
        &ImportOptions {
            units: Units::Millimetres,
            ..opts.clone()
        },
        &["--units mm"],
    );
    // An up axis given that is not the body's.
    expect(
        &p,
        &ImportOptions {
            up: UpAxis::Y,
            ..opts.clone()
        },
        &["--up"],
    );
    // Not a mesh format it reads; a file that is not there.
    let p = dir.path().join("mug.ply");
    std::fs::write(&p, "ply\n").unwrap();
    expect(&p, &opts, &["unsupported mesh format `ply`", ".obj or .stl"]);
    expect(&dir.path().join("missing.stl"), &opts, &["not found"]);
    let p = dir.path().join("garbage.stl");
    std::fs::write(&p, "solid x\n facet nonsense\n").unwrap();
    expect(&p, &opts, &["cannot read STL"]);
}
