//! Decides at build time whether the Python-client tests can run, so that
//! without `LHGD_PYTHON` they are *ignored* — nextest's summary then counts
//! them as "skipped" — instead of passing without having run.

fn main() {
    println!("cargo::rerun-if-env-changed=LHGD_PYTHON");
    println!("cargo::rustc-check-cfg=cfg(lhgd_python)");
    if std::env::var_os("LHGD_PYTHON").is_some_and(|p| !p.is_empty()) {
        println!("cargo::rustc-cfg=lhgd_python");
    }
}
