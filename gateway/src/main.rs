//! `lhgd-gateway`: serves the local `lhgd-daemon` to other hosts over Zenoh.
//!
//! `lhgd-gateway --service lhgd/goal_pose --key lhgd/planner-1/goal_pose --listen tcp/10.0.0.5:7447`
//! (defaults: the daemon's default service, `lhgd/<hostname>/goal_pose`,
//! and loopback only: `tcp/127.0.0.1:7447`). Stops on SIGINT/SIGTERM.

fn main() -> std::process::ExitCode {
    lhgd_gateway::main()
}
