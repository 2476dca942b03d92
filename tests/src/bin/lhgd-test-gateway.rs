//! The gateway exactly as shipped (`lhgd_gateway::main`), built in this
//! package so the cross-process tests can find it (`CARGO_BIN_EXE_…`).

fn main() -> std::process::ExitCode {
    lhgd_gateway::main()
}
