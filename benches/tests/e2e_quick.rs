//! The end-to-end benchmark harness works: `e2e --quick` spawns its daemons
//! and clients, stops by itself and writes a report with every path.
//! (Timings are not asserted: benchmarks never gate CI on speed.)

use std::process::Command;

#[test]
fn e2e_quick_runs_every_path_and_writes_its_report() {
    let out = tempfile::tempdir().unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_e2e"))
        .args(["--quick", "--out"])
        .arg(out.path())
        .status()
        .expect("run e2e");
    assert!(status.success());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("e2e.json")).unwrap()).unwrap();
    let rows = report["rows"].as_array().unwrap();
    for path in [
        "in-process",
        "iceoryx2",
        "iceoryx2, batching off",
        "iceoryx2 IPC-only",
        "UDS+bincode IPC-only",
        "UDS+bincode",
    ] {
        let row = rows
            .iter()
            .find(|r| r["path"] == path)
            .unwrap_or_else(|| panic!("no `{path}` row in {report}"));
        assert_eq!(row["errors"], 0, "{row}");
        assert!(row["n"].as_u64().unwrap() > 0, "{row}");
        assert!(row["p50_us"].as_f64().unwrap() > 0.0, "{row}");
    }
    let png = std::fs::read(out.path().join("e2e.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}
