//! The `lhgd` binary end to end: assets regenerate byte-identically (and equal
//! the committed ones), show-scene writes a picture, bad paths fail clearly.

use std::path::{Path, PathBuf};
use std::process::Command;

fn lhgd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lhgd"))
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
        summary.contains("mug_unseen_004") && summary.contains("rectangular"),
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
    assert_eq!(names.len(), 15 * 2 + 5 * 2 + 1);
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
        .args(["show-scene", "--panel-px", "96", "--assets"])
        .arg(repo_assets())
        .arg("--out")
        .arg(&png)
        .arg("--obj")
        .arg(&obj)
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
        .arg(&png)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let out = String::from_utf8_lossy(&run.stdout);
    assert!(
        out.contains("4 candidates") && out.lines().filter(|l| l.contains(" curved ")).count() >= 1,
        "{out}"
    );
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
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
        .arg(&png)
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
fn eval_quick_writes_every_table_with_computed_numbers() {
    let tmp = tempfile::tempdir().unwrap();
    let run = lhgd()
        .args(["eval", "--quick", "--k", "4"])
        .arg("--assets")
        .arg(repo_assets())
        .arg("--weights")
        .arg(repo_assets().join("weights"))
        .arg("--out")
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let md = std::fs::read_to_string(tmp.path().join("EVAL.md")).unwrap();
    for section in [
        "## Table I",
        "## Table II",
        "## Table III",
        "## Fig. 9",
        "## Beyond the paper",
        "procedural mugs",
    ] {
        assert!(md.contains(section), "no `{section}` in:\n{md}");
    }
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("eval.json")).unwrap()).unwrap();
    let rows = |t: &str| j[t].as_array().unwrap_or_else(|| panic!("no {t}")).clone();
    for t in ["table1", "table2", "table3", "fig9", "robustness"] {
        for r in rows(t) {
            for key in ["sr_nt", "sr_total", "drop_test", "rejected"] {
                let v = r[key]
                    .as_f64()
                    .unwrap_or_else(|| panic!("{t}: {key} missing in {r}"));
                assert!((0.0..=1.0).contains(&v), "{t}: {key} = {v}");
            }
        }
    }
    assert_eq!(rows("fig9").len(), 5);
    // The wrong instruction is refused every time; the right ones are answered.
    let t3 = rows("table3");
    assert_eq!(t3[2]["rejected"], 1.0, "{t3:?}");
    assert_eq!(t3[0]["rejected"], 0.0, "{t3:?}");
    // On the multimodal task the regression baseline does not beat LHGD.
    let t1 = rows("table1");
    let lhgd_sr = t1[0]["sr_total"].as_f64().unwrap() + t1[1]["sr_total"].as_f64().unwrap();
    let reg_sr = t1[2]["sr_total"].as_f64().unwrap() + t1[3]["sr_total"].as_f64().unwrap();
    assert!(reg_sr <= lhgd_sr, "regression {reg_sr} > LHGD {lhgd_sr}");
    assert_eq!(&std::fs::read(tmp.path().join("fig9.png")).unwrap()[1..4], b"PNG");
}
