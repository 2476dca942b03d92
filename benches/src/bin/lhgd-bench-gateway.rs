//! The gateway exactly as shipped (`lhgd_gateway::main`), built in this
//! package so that `e2e` finds it beside itself whatever cargo built
//! (a test run builds only the binaries of the package under test).

fn main() -> std::process::ExitCode {
    lhgd_gateway::main()
}
