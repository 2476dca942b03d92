//! The `lhgd` binary end to end: assets regenerate byte-identically (and equal
//! the committed ones), show-scene writes a picture, bad paths fail clearly,
//! and the one grammar holds (`--out` a folder, `--weights` one model).

use std::path::{Path, PathBuf};
use std::process::Command;

fn lhgd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lhgd"))
}

/// `lhgd args` run in `dir`; the test fails with its output unless it
/// succeeds. Returns its stdout.
fn lhgd_ok(dir: &Path, args: &[&str]) -> String {
    let out = lhgd().args(args).current_dir(dir).output().unwrap();
    assert!(
        out.status.success(),
        "lhgd {args:?}:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The smallest library `lhgd assets` makes, in `dir/assets`: one mug of
/// each split and the five racks.
fn tiny_assets(dir: &Path) {
    lhgd_ok(
        dir,
        &[
            "assets",
            "--train-mugs",
            "1",
            "--unseen-mugs",
            "1",
            "--out-of-family-mugs",
            "1",
            "--train-racks",
            "1",
            "--unseen-racks",
            "1",
            "--out-of-family-racks",
            "1",
        ],
    );
}

fn repo_assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets")
}

fn files_under(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

#[test]
fn assets_regenerate_byte_identical_to_the_committed_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("assets");
    let run = lhgd().args(["assets", "--out"]).arg(&out).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let summary = String::from_utf8_lossy(&run.stdout);
    assert!(
        summary.contains("mug_unseen_004")
            && summary.contains("mug_ood_000")
            && summary.contains("rectangular"),
        "{summary}"
    );

    let committed = repo_assets();
    let names = files_under(&out);
    // `assets/weights/` holds trained files, not generated ones.
    let generated: Vec<PathBuf> = files_under(&committed)
        .into_iter()
        .filter(|p| !p.starts_with("weights"))
        .collect();
    assert_eq!(names, generated, "file lists differ");
    use lhgd_engine::scene::library::{
        DEFAULT_OUT_OF_FAMILY_MUGS, DEFAULT_OUT_OF_FAMILY_RACKS, DEFAULT_TRAIN_MUGS, DEFAULT_TRAIN_RACKS,
        DEFAULT_UNSEEN_MUGS, DEFAULT_UNSEEN_RACKS,
    };
    assert_eq!(
        names.len(),
        (DEFAULT_TRAIN_MUGS + DEFAULT_UNSEEN_MUGS + DEFAULT_OUT_OF_FAMILY_MUGS) * 2
            + (5 + DEFAULT_TRAIN_RACKS + DEFAULT_UNSEEN_RACKS + DEFAULT_OUT_OF_FAMILY_RACKS) * 2
            + 1
    );
    for n in &names {
        let a = std::fs::read(out.join(n)).unwrap();
        let b = std::fs::read(committed.join(n)).unwrap();
        assert!(
            a == b,
            "{} differs from the committed file; rerun `lhgd assets --out assets`",
            n.display()
        );
    }
}

#[test]
fn a_different_seed_gives_different_mugs_but_the_same_racks() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("a");
    let run = lhgd()
        .args([
            "assets",
            "--seed",
            "7",
            "--train-mugs",
            "2",
            "--unseen-mugs",
            "1",
            "--out-of-family-mugs",
            "1",
            "--train-racks",
            "1",
            "--unseen-racks",
            "0",
            "--out-of-family-racks",
            "0",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success());
    let mine = std::fs::read(out.join("mugs/mug_train_000.json")).unwrap();
    let committed = std::fs::read(repo_assets().join("mugs/mug_train_000.json")).unwrap();
    assert_ne!(mine, committed);
    assert_eq!(
        std::fs::read(out.join("racks/rack_curve.obj")).unwrap(),
        std::fs::read(repo_assets().join("racks/rack_curve.obj")).unwrap()
    );
}

#[test]
fn show_scene_writes_a_png_and_an_obj_and_every_placement_succeeds() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("scene.png");
    let obj = tmp.path().join("scene.obj");
    let run = lhgd()
        .args(["show-scene", "--panel-px", "96", "--obj", "--assets"])
        .arg(repo_assets())
        .arg("--out")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let table = String::from_utf8_lossy(&run.stdout);
    assert_eq!(table.matches(" yes").count(), 10, "{table}");
    assert!(!table.contains(" NO"), "{table}");
    let img = std::fs::read(&png).unwrap();
    assert_eq!(&img[1..4], b"PNG");
    assert!(
        std::fs::read_to_string(&obj)
            .unwrap()
            .lines()
            .filter(|l| l.starts_with("f "))
            .count()
            > 5000
    );
}

#[test]
fn a_missing_asset_folder_fails_with_the_fix() {
    let run = lhgd()
        .args(["show-scene", "--assets", "/nonexistent/dir"])
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("index.json") && err.contains("lhgd assets"), "{err}");
    let run = lhgd()
        .args(["show-scene", "--rack", "rack_red", "--assets"])
        .arg(repo_assets())
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("unknown rack `rack_red`") && err.contains("rack_height"),
        "{err}"
    );
}

#[test]
fn plan_prints_ranked_candidates_and_writes_the_scene() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("plan.png");
    let run = lhgd()
        .args([
            "plan",
            "--obj",
            "--k",
            "4",
            "--rack",
            "rack_curve",
            "--instruction",
            "place the mug on the curved rack",
        ])
        .arg("--assets")
        .arg(repo_assets())
        .arg("--weights")
        .arg(repo_assets().join("weights/lhgd"))
        .arg("--out")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let out = String::from_utf8_lossy(&run.stdout);
    assert!(
        out.contains("4 candidates") && out.lines().filter(|l| l.contains(" curved ")).count() >= 1,
        "{out}"
    );
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    assert!(
        std::fs::read_to_string(tmp.path().join("plan.obj"))
            .unwrap()
            .lines()
            .any(|l| l.starts_with("f "))
    );
    let bad = lhgd()
        .args([
            "plan",
            "--instruction",
            "place the mug on the red rack",
            "--assets",
        ])
        .arg(repo_assets())
        .arg("--weights")
        .arg(repo_assets().join("weights/lhgd"))
        .arg("--out")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("\"red\" is not a hook attribute") && err.contains("UngroundedInstruction"),
        "{err}"
    );
}

#[test]
fn eval_quick_writes_every_table_with_computed_numbers_and_keeps_the_commentary() {
    let tmp = tempfile::tempdir().unwrap();
    let report = tmp.path().join("REPORT.md");
    std::fs::write(
        &report,
        "# old numbers\n\n## Commentary (kept by `lhgd eval`)\n\nOur words, kept.\n",
    )
    .unwrap();
    let run = lhgd()
        .args(["eval", "--quick", "--k", "4"])
        .arg("--assets")
        .arg(repo_assets())
        .arg("--models")
        .arg(repo_assets().join("weights"))
        .arg("--out")
        .arg(tmp.path().join("eval"))
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let out = tmp.path().join("eval");
    let md = std::fs::read_to_string(out.join("EVAL.md")).unwrap();
    for section in [
        "## The user's setting first",
        "(primary)",
        "## Table I",
        "## Table II",
        "## Table III",
        "parser bypassed",
        "## Fig. 9",
        "ΔT ∘ T_true",
        "independent mesh judge",
        "Where the top answers went",
        "## Fast mode",
        "paired Δ",
    ] {
        assert!(md.contains(section), "no `{section}` in:\n{md}");
    }
    // The report is the same run, with the old numbers gone and the commentary kept.
    let kept = std::fs::read_to_string(&report).unwrap();
    assert!(
        kept.starts_with(&md.replace("(fig9.png)", "(eval/fig9.png)")),
        "{kept}"
    );
    assert!(
        kept.ends_with("## Commentary (kept by `lhgd eval`)\n\nOur words, kept.\n")
            && !kept.contains("old numbers")
    );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval.json")).unwrap()).unwrap();
    let rows = |t: &str| j[t].as_array().unwrap_or_else(|| panic!("no {t}")).clone();
    for t in ["settings", "table1", "table2", "table3", "fig9", "steps"] {
        for r in rows(t) {
            for key in [
                "sr_nt_one_sample",
                "top1_raw",
                "sr_total",
                "drop_test",
                "rejected",
            ] {
                let v = r[key]
                    .as_f64()
                    .unwrap_or_else(|| panic!("{t}: {key} missing in {r}"));
                assert!((0.0..=1.0).contains(&v), "{t}: {key} = {v}");
            }
            let ci = r["sr_total_wilson95"].as_array().unwrap();
            let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
            let sr = r["sr_total"].as_f64().unwrap();
            assert!(lo <= sr && sr <= hi, "{t}: {sr} outside [{lo}, {hi}]");
        }
    }
    assert_eq!(rows("fig9").len(), 5);
    // Fast mode under --quick: T = 50 and one fewer-step T, per split, the
    // fast rows paired with the reference (lost + gained ≤ trials).
    let steps = rows("steps");
    assert_eq!(steps.len(), 4, "{steps:?}");
    assert_eq!(steps[0]["steps"], 50);
    assert_eq!(steps[1]["steps"], 25);
    let d = steps[1]["paired_delta"].as_f64().unwrap();
    let sr = |r: &serde_json::Value| r["sr_total"].as_f64().unwrap();
    assert!((d - (sr(&steps[1]) - sr(&steps[0]))).abs() < 1e-9, "{steps:?}");
    // Two blocks (unseen, out of family) of seven settings.
    assert_eq!(rows("settings").len(), 14);
    // The imported-mesh row ran on imported meshes, not refused for want of one.
    assert!(md.contains("*Imported meshes*: 1 of 1 mugs imported"), "{md}");
    let imported = rows("settings")
        .into_iter()
        .find(|r| {
            r["label"]
                .as_str()
                .is_some_and(|s| s.contains("imported from an awkward file"))
        })
        .expect("an imported-mesh row");
    assert_eq!(imported["rejected"], 0.0, "{imported}");
    // The wrong instruction is refused every time; the right ones are answered.
    let t3 = rows("table3");
    assert_eq!(t3.len(), 5);
    assert_eq!(t3[4]["rejected"], 1.0, "{t3:?}");
    assert_eq!(t3[0]["rejected"], 0.0, "{t3:?}");
    assert_eq!(&std::fs::read(out.join("fig9.png")).unwrap()[1..4], b"PNG");
}

/// A model whose config.json says it saw a mug the evaluation holds out is refused.
#[test]
fn eval_refuses_a_model_trained_on_a_held_out_mug() {
    let lib = lhgd_engine::scene::AssetLibrary::load(&repo_assets()).unwrap();
    let leaked = lib.mug("mug_unseen_000").unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("weights/lhgd");
    std::fs::create_dir_all(&dir).unwrap();
    let mut cfg: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(repo_assets().join("weights/lhgd/config.json")).unwrap(),
    )
    .unwrap();
    cfg["notes"]["train_mug_digests"] = serde_json::json!({ "renamed_mug": lhgd::train::mug_digest(leaked) });
    std::fs::write(dir.join("config.json"), cfg.to_string()).unwrap();
    let run = lhgd()
        .args(["eval", "--quick"])
        .arg("--assets")
        .arg(repo_assets())
        .arg("--models")
        .arg(tmp.path().join("weights"))
        .arg("--out")
        .arg(tmp.path().join("eval"))
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("mug_unseen_000") && err.contains("holds out"),
        "{err}"
    );
}

/// The older spellings of the grammar fail before any work, naming the new one.
#[test]
fn old_spellings_are_refused_with_the_new_one() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("demo.png");
    let cases: Vec<(Vec<std::ffi::OsString>, &str)> = vec![
        (
            vec!["demo".into(), "--out".into(), png.clone().into()],
            "is a folder for every lhgd command",
        ),
        (
            vec!["plan".into(), "--out".into(), tmp.path().join("p.obj").into()],
            "is a folder for every lhgd command",
        ),
        (
            vec![
                "show-scene".into(),
                "--obj".into(),
                tmp.path().join("s.obj").into(),
            ],
            "--obj is a flag now",
        ),
        (
            vec![
                "eval".into(),
                "--quick".into(),
                "--weights".into(),
                repo_assets().join("weights").into(),
            ],
            "takes their parent folder as --models",
        ),
        (
            vec![
                "plan".into(),
                "--weights".into(),
                repo_assets().join("weights").into(),
            ],
            "`--weights` is one model's folder: use --weights",
        ),
    ];
    for (args, expected) in cases {
        let run = lhgd()
            .args(&args)
            .arg("--assets")
            .arg(repo_assets())
            .current_dir(tmp.path())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{args:?} succeeded");
        assert!(err.contains(expected), "{args:?}: {err}");
    }
    assert!(
        !png.exists() && !tmp.path().join("eval").exists(),
        "a refused command wrote nothing"
    );
}

/// With no paths given, `assets` → `dataset` → `train` → `plan` chain in one
/// folder: each command finds what the one before wrote, and the trained model
/// folder carries its own instruction table.
#[test]
fn the_commands_chain_with_their_default_paths() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| lhgd_ok(tmp.path(), args);
    tiny_assets(tmp.path());
    run(&[
        "dataset",
        "--demos",
        "1",
        "--samples-per-demo",
        "1",
        "--points",
        "256",
        "--quiet",
    ]);
    assert!(tmp.path().join("data/ds2/dataset.lhgd").is_file());
    let table = repo_assets().join("weights/lhgd/language.json");
    let trained = run(&[
        "train",
        "--epochs",
        "3",
        "--batch",
        "4",
        "--draws",
        "1",
        "--quiet",
        "--language",
        table.to_str().unwrap(),
    ]);
    let model = tmp.path().join("assets/weights/lhgd");
    assert!(trained.contains("trained 3 epochs"), "{trained}");
    for f in ["config.json", "model.bpk", "language.json"] {
        assert!(model.join(f).is_file(), "no {f} in the trained model's folder");
    }
    // The weights written are the epoch with the lowest validation loss, and
    // config.json says which one.
    let csv = std::fs::read_to_string(model.join("loss.csv")).unwrap();
    let vals: Vec<(u64, f64)> = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[2].parse().unwrap())
        })
        .collect();
    assert_eq!(vals.len(), 3, "{csv}");
    let lowest = vals.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["notes"]["kept_epoch"].as_u64(), Some(lowest), "{csv}");
    assert!(trained.contains(&format!("kept epoch {lowest}")), "{trained}");
    assert_eq!(
        std::fs::read(model.join("model.bpk")).unwrap(),
        std::fs::read(model.join("best/model.bpk")).unwrap(),
        "model.bpk holds the kept epoch's weights"
    );
    let planned = run(&["plan", "--k", "2"]);
    assert!(planned.contains("2 candidates"), "{planned}");
    assert!(tmp.path().join("plan.png").is_file());
}

/// A user's mesh of a held-out mug — millimetres, y-up, turned and moved —
/// is imported into an assets folder, registered, and planned for by id;
/// importing over it, or over a shipped id, is refused with the fix.
#[test]
fn a_users_mug_mesh_is_imported_registered_and_planned_for() {
    use lhgd_engine::geometry::{Rot, Vec3, pose};
    use lhgd_engine::scene::AssetLibrary;
    use lhgd_engine::scene::mesh::TriMesh;

    let tmp = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| lhgd().args(args).current_dir(tmp.path()).output().unwrap();
    let ok = |args: &[&str]| lhgd_ok(tmp.path(), args);
    tiny_assets(tmp.path());
    let lib = AssetLibrary::load(&repo_assets()).unwrap();
    let mug = lib.mug("mug_unseen_003").unwrap();
    // Upright in its y-up file, the handle turned 2 rad away from +x, moved.
    let placed = pose(Rot::from_rotation_z(2.0), Vec3::new(0.05, -0.2, 0.3));
    let y_up = Rot::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    let file = TriMesh {
        vertices: mug
            .mesh
            .vertices
            .iter()
            .map(|&v| y_up * placed.transform_point(v) * 1000.0)
            .collect(),
        triangles: mug.mesh.triangles.clone(),
    };
    std::fs::write(tmp.path().join("my cup.obj"), file.to_obj("scanned")).unwrap();
    let imported = ok(&["mug", "import", "my cup.obj", "--up", "y"]);
    for needle in [
        "mug `my_cup`",
        "units: mm",
        "handle opening",
        "registered in assets/index.json",
    ] {
        assert!(imported.contains(needle), "{needle:?} in\n{imported}");
    }
    let index = std::fs::read_to_string(tmp.path().join("assets/index.json")).unwrap();
    assert!(
        index.contains("\"my_cup\"") && index.contains("\"user\""),
        "{index}"
    );
    let weights = repo_assets().join("weights/lhgd");
    let planned = ok(&[
        "plan",
        "--mug",
        "my_cup",
        "--k",
        "2",
        "--weights",
        weights.to_str().unwrap(),
    ]);
    assert!(planned.contains("2 candidates"), "{planned}");
    // Again under the same id: refused unless --force; a shipped id: refused.
    let again = run(&["mug", "import", "my cup.obj"]);
    let msg = String::from_utf8_lossy(&again.stderr);
    assert!(!again.status.success() && msg.contains("--force"), "{msg}");
    ok(&["mug", "import", "my cup.obj", "--force"]);
    let shipped = run(&["mug", "import", "my cup.obj", "--id", "mug_train_000"]);
    let msg = String::from_utf8_lossy(&shipped.stderr);
    assert!(
        !shipped.status.success() && msg.contains("shipped train mug"),
        "{msg}"
    );
    let bad = run(&["mug", "import", "my cup.obj", "--id", "a/b"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("letters, digits"));
}

/// `lhgd rack example` then `lhgd rack import`, as the README's worked example
/// runs them: the rack is imported, registered in a copy of the assets'
/// index, and its instructions listed; a missing hooks file is named.
#[test]
fn a_users_rack_is_imported_registered_and_its_instructions_listed() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    tiny_assets(dir);
    lhgd_ok(dir, &["rack", "example", "--out", "mine"]);
    let out = lhgd_ok(dir, &["rack", "import", "mine/my_rack.obj", "--up", "y"]);
    for needle in [
        "units: mm",
        "instructions this rack understands",
        "\"place the mug on the blue rack\" → hook_2",
        "\"place the mug on the left rack\" → hook_0",
        "registered `my_rack`",
    ] {
        assert!(out.contains(needle), "`{needle}` missing:\n{out}");
    }
    let lib = lhgd_engine::scene::AssetLibrary::load(&dir.join("assets")).unwrap();
    let rack = lib.load_family_rack("my_rack").unwrap();
    assert_eq!(rack.meta.split, lhgd_engine::scene::rack_family::RackSplit::User);
    assert_eq!(rack.hooks.len(), 3);
    // Again without --force: refused; with it: replaced.
    let again = lhgd()
        .args(["rack", "import", "mine/my_rack.obj", "--up", "y"])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    lhgd_ok(
        dir,
        &["rack", "import", "mine/my_rack.obj", "--up", "y", "--force"],
    );
    let missing = lhgd()
        .args([
            "rack",
            "import",
            "mine/my_rack.obj",
            "--hooks",
            "nope.json",
            "--id",
            "other",
        ])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nope.json"));
}
