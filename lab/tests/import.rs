//! `lhgd mug import` on the meshes people really have, made here from the
//! held-out procedural mugs in awkward forms: millimetres or centimetres, y-up,
//! turned and moved anywhere, STL, an open rim, overlapping body and handle
//! shells (every procedural mug is one). Each import must land in the mug's
//! own frame (≤ 1 mm, ≤ 1°) and give the same success verdicts as the
//! original; each form it cannot repair must fail with a message naming it.

use std::path::{Path, PathBuf};

use lhgd::awkward::{FORMS, write};
use lhgd_engine::geometry::{Pose, Rot, Vec3, compose, geodesic_deg, inverse, pose};
use lhgd_engine::scene::import::{ImportError, ImportOptions, Units, UpAxis, import_mug};
use lhgd_engine::scene::mesh::TriMesh;
use lhgd_engine::scene::mug::MugSplit;
use lhgd_engine::scene::success::verdict;
use lhgd_engine::scene::{AssetLibrary, HangSide, Mug, hang_pose};
use rand::SeedableRng;

fn committed_assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets")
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
    let mugs: Vec<&Mug> = lib
        .split(MugSplit::Unseen)
        .take(4)
        .chain(lib.split(MugSplit::OutOfFamily).take(2))
        .collect();
    let mut worst = (0.0f32, 0.0f32);
    for (k, mug) in mugs.iter().enumerate() {
        let form = FORMS[k % FORMS.len()];
        let written = write(mug, form, dir.path(), &mug.meta.id, &mut rng).unwrap();
        let path = &written.path;
        // A coarser decomposition than the default keeps the test quick; the
        // verdicts must agree even so.
        let opts = ImportOptions {
            vhacd_resolution: 64,
            ..ImportOptions::new(&format!("imported_{k}"))
        };
        let imported = import_mug(path, &opts).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            (imported.scale * form.per_metre - 1.0).abs() < 1e-6,
            "{:?}",
            imported.report
        );
        // Composed, the original's frame to the imported one's.
        let orig_to_imp = compose(&imported.file_to_mug, &written.mug_to_file);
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
    // A handle whose opening admits no hook: reach and span shrunk until the
    // free disk is about 3 mm in radius, below the thinnest hook's 5 mm.
    let mut tight = mug.meta.params.clone().expect("a procedural mug");
    tight.handle_reach = 2.0 * tight.handle_radius + 0.006;
    tight.handle_span = 2.0 * tight.handle_radius + 0.012;
    let p = dir.path().join("tight.obj");
    std::fs::write(&p, tight.build().mesh.to_obj("tight handle")).unwrap();
    let e = expect(&p, &opts, &["clearance", "thinnest hook", "cannot hang"]);
    assert!(matches!(e, ImportError::OpeningTooSmall { .. }), "{e:?}");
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

/// The awkward file `lhgd eval` writes of mug `id`: seed 1, stream `place`
/// (its place among the held-out mugs), the form of that place.
fn eval_awkward_file(
    lib: &AssetLibrary,
    id: &str,
    place: u64,
    dir: &Path,
    name: &str,
) -> lhgd::awkward::Written {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    rng.set_stream(place);
    let form = FORMS[place as usize % FORMS.len()];
    write(lib.mug(id).unwrap(), form, dir, name, &mut rng).unwrap()
}

/// parry's decomposition panics on a degenerate clipping hull for this mug in
/// this form (found by `lhgd eval`'s imports at 96³): the import catches it
/// and retries on a finer grid instead of failing or crashing.
#[test]
fn a_decomposition_parry_fails_on_is_retried_on_a_finer_grid() {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let written = eval_awkward_file(&lib, "mug_unseen_010", 10, dir.path(), "retried");
    let imported =
        lhgd::cmd::without_panic_messages(|| import_mug(&written.path, &ImportOptions::new("retried")))
            .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        imported.report.iter().any(|l| l.contains("VHACD resolution 104")),
        "the finer grid was used: {:#?}",
        imported.report
    );
}

/// The eval's awkward file of `mug_unseen_011` (mm, y-up, STL, open rim, at
/// the eval's seed-1 pose): when the import's frame came from the single-view
/// estimator, whose wall refit leaned 4° on this dense surface sample, the
/// import lost the handle's opening. It uses the whole-surface estimate.
#[test]
fn a_mug_whose_wall_refit_leans_imports_to_its_own_frame() {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let written = eval_awkward_file(&lib, "mug_unseen_011", 11, dir.path(), "leaning");
    let opts = ImportOptions {
        vhacd_resolution: 64,
        ..ImportOptions::new("leaning")
    };
    let imported = lhgd::cmd::without_panic_messages(|| import_mug(&written.path, &opts))
        .unwrap_or_else(|e| panic!("{e}"));
    let e = compose(&imported.file_to_mug, &written.mug_to_file);
    let degrees = geodesic_deg(e.rotation, Rot::IDENTITY);
    assert!(
        degrees < 1.0 && e.translation.length() < 0.001,
        "{degrees}° / {} mm",
        e.translation.length() * 1e3
    );
}
