//! The Python example speaks the documented wire layout to a real daemon.
//! Needs `LHGD_PYTHON` (a Python with the iceoryx2 0.10 bindings and NumPy)
//! when the tests are built; `.ci/run` provides one. Built without it, the
//! tests are ignored (`build.rs`), so the runner's summary counts them as skipped.

use std::path::Path;
use std::time::Duration;

use lhgd_tests::harness::{DaemonProcess, small_config, unique_service};
use lhgd_tests::{repo_root, wire_md_table};

/// Runs `examples/python/<script>` with `args` against a fresh daemon on its
/// own service (appended as `--service`), stops the daemon cleanly, and returns
/// the script's stdout. The Python is `LHGD_PYTHON` at run time, else the one
/// the tests were built with.
fn run_python(tag: &str, script: &str, args: &[&str]) -> String {
    let python = std::env::var("LHGD_PYTHON")
        .ok()
        .filter(|p| !p.is_empty())
        .or(option_env!("LHGD_PYTHON").map(str::to_owned))
        .expect("LHGD_PYTHON names a Python with `iceoryx2==0.10.0` and numpy");
    let dir = tempfile::tempdir().unwrap();
    let service = unique_service(tag);
    let config = small_config(dir.path(), &service, &[]);
    let mut d = DaemonProcess::start(
        Path::new(env!("CARGO_BIN_EXE_lhgd-test-daemon")),
        &config,
        &service,
        &[],
        Duration::from_secs(60),
    );
    let out = std::process::Command::new(&python)
        .arg(repo_root().join("examples/python").join(script))
        .args(["--service", &service])
        .args(args)
        .output()
        .expect("run python");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    d.signal("TERM");
    assert!(d.wait_exit(Duration::from_secs(20)).success());
    stdout
}

#[test]
#[cfg_attr(not(lhgd_python), ignore = "LHGD_PYTHON was unset at build time")]
fn the_python_example_gets_ranked_goal_poses() {
    let stdout = run_python(
        "python",
        "hang_mug.py",
        &["--k", "4", "--cycles", "2", "--points", "512"],
    );
    for cycle in 0..2 {
        assert!(
            stdout.contains(&format!("cycle {cycle}: 4 candidates, hook higher")),
            "{stdout}"
        );
    }
    assert!(stdout.contains("#0: goal xyz"), "{stdout}");
}

#[test]
#[cfg_attr(not(lhgd_python), ignore = "LHGD_PYTHON was unset at build time")]
fn the_python_client_gets_every_documented_status() {
    let stdout = run_python("pyerr", "wire_errors.py", &[]);
    let documented = wire_md_table("### Which request gets which status");
    let answered: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    assert_eq!(answered.len(), documented.len(), "{stdout}");
    for row in &documented {
        let got = answered
            .iter()
            .find(|a| a["case"] == row[0].as_str())
            .unwrap_or_else(|| panic!("the Python client did not send {}: {stdout}", row[0]));
        assert_eq!(got["status"], row[2].as_str(), "case {}: {got}", row[0]);
        assert!(!got["message"].as_str().unwrap_or("").is_empty(), "{got}");
    }
}
