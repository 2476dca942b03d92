//! The Python example speaks the documented wire layout to a real daemon.
//! Needs `LHGD_PYTHON` (a Python with the iceoryx2 0.10 bindings and NumPy);
//! `.ci/run` provides one.

use std::path::Path;
use std::time::Duration;

use lhgd_tests::harness::{DaemonProcess, small_config, unique_service};
use lhgd_tests::repo_root;

#[test]
fn the_python_example_gets_ranked_goal_poses() {
    let Ok(python) = std::env::var("LHGD_PYTHON") else {
        eprintln!("skipped: set LHGD_PYTHON to a Python with `iceoryx2==0.10.0` and numpy");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let service = unique_service("python");
    let config = small_config(dir.path(), &service, &[]);
    let mut d = DaemonProcess::start(
        Path::new(env!("CARGO_BIN_EXE_lhgd-test-daemon")),
        &config,
        &service,
        &[],
        Duration::from_secs(60),
    );
    let out = std::process::Command::new(&python)
        .arg(repo_root().join("examples/python/hang_mug.py"))
        .args([
            "--service",
            &service,
            "--k",
            "4",
            "--cycles",
            "2",
            "--points",
            "512",
        ])
        .output()
        .expect("run python");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    for cycle in 0..2 {
        assert!(
            stdout.contains(&format!("cycle {cycle}: 4 candidates, hook higher")),
            "{stdout}"
        );
    }
    assert!(stdout.contains("#0: goal xyz"), "{stdout}");
    d.signal("TERM");
    assert!(d.wait_exit(Duration::from_secs(20)).success());
}
