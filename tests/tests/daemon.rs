//! The daemon and its clients as real processes over iceoryx2: concurrent
//! clients, bad input, limits, dying clients, a second daemon, SIGTERM and
//! SIGKILL + restart. Every loop is bounded; every wait has a timeout.

use std::path::Path;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use lhgd_client::{Client, ClientConfig, ClientError};
use lhgd_shared::wire::ServiceNames;
use lhgd_tests::clients::mug_query;
use lhgd_tests::harness::{DaemonProcess, run_client, small_config, unique_service, wait_for_stdout_line};

const DAEMON: &str = env!("CARGO_BIN_EXE_lhgd-test-daemon");
const CLIENT: &str = env!("CARGO_BIN_EXE_lhgd-test-client");
const READY: Duration = Duration::from_secs(60);

fn start(tag: &str, overrides: &[(&str, &str)], extra: &[&str]) -> (tempfile::TempDir, DaemonProcess) {
    let dir = tempfile::tempdir().unwrap();
    let service = unique_service(tag);
    let config = small_config(dir.path(), &service, overrides);
    let d = DaemonProcess::start(Path::new(DAEMON), &config, &service, extra, READY);
    (dir, d)
}

fn client_args(service: &str, mode: &str, requests: usize, seed: u64) -> Vec<String> {
    [
        "--service",
        service,
        "--mode",
        mode,
        "--requests",
        &requests.to_string(),
        "--seed",
        &seed.to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn summary(stdout: &str) -> serde_json::Value {
    serde_json::from_str(stdout.lines().last().unwrap_or("")).unwrap_or_else(|e| panic!("{e}: {stdout}"))
}

/// Whether any of the daemon's three services still exists.
fn services_exist(service: &str) -> bool {
    let names = ServiceNames::new(service);
    let cfg = Config::global_config();
    let exists = |n: &str, p: MessagingPattern| {
        ipc::Service::does_exist(&ServiceName::new(n).unwrap(), cfg, p).unwrap_or(true)
    };
    exists(&names.requests, MessagingPattern::RequestResponse)
        || exists(&names.wake_daemon, MessagingPattern::Event)
        || exists(&names.wake_clients, MessagingPattern::Event)
}

fn stop(mut d: DaemonProcess) -> String {
    d.signal("TERM");
    let status = d.wait_exit(Duration::from_secs(20));
    let log = d.log_text();
    assert!(status.success(), "exit {status} after SIGTERM:\n{log}");
    assert!(log.contains("stopped: services removed"), "{log}");
    assert!(
        !services_exist(&d.service),
        "services of {} left behind",
        d.service
    );
    log
}

fn connect(service: &str, timeout: Duration) -> Result<Client, ClientError> {
    Client::connect(&ClientConfig {
        service: service.into(),
        timeout,
        max_points: 4096,
        ..ClientConfig::default()
    })
}

#[test]
fn four_client_processes_get_valid_answers_then_sigterm_exits_cleanly() {
    let (_dir, d) = start("four", &[], &[]);
    let clients: Vec<_> = (0..4)
        .map(|i| {
            let args = client_args(&d.service, "valid", 50, 10 + i);
            std::thread::spawn(move || run_client(Path::new(CLIENT), &args, Duration::from_secs(300)))
        })
        .collect();
    for c in clients {
        let (status, out, err) = c.join().unwrap();
        assert!(status.success(), "client failed: {out}\n{err}");
        let s = summary(&out);
        assert_eq!(s["ok"], 50, "{s}");
        assert_eq!(s["invalid"], 0, "{s}");
    }
    let log = stop(d);
    assert!(log.contains("received=200"), "{log}");
    assert!(log.contains("answered=200"), "{log}");
}

#[test]
fn malformed_requests_get_their_status_and_valid_ones_their_answers() {
    let (_dir, d) = start("mixed", &[], &[]);
    // 51 requests: every third is broken, cycling through all 17 malformations.
    let (status, out, err) = run_client(
        Path::new(CLIENT),
        &client_args(&d.service, "mixed", 51, 3),
        Duration::from_secs(300),
    );
    assert!(status.success(), "{out}\n{err}");
    let s = summary(&out);
    assert_eq!(s["wrong_status"], 0, "{s}");
    assert_eq!(s["ok"], 34, "{s}");
    assert_eq!(s["invalid"], 0, "{s}");
    stop(d);
}

#[test]
fn a_ninth_client_is_refused_when_eight_are_configured() {
    let (_dir, d) = start("limit", &[], &[]);
    let clients: Vec<Client> = (0..8)
        .map(|_| connect(&d.service, Duration::from_secs(30)).expect("within the limit"))
        .collect();
    match connect(&d.service, Duration::from_secs(30)) {
        Err(e @ ClientError::TooManyClients { .. }) => {
            assert!(e.to_string().contains("iceoryx2.max_clients"), "{e}");
        }
        Err(e) => panic!("expected TooManyClients, got {e}"),
        Ok(_) => panic!("a ninth client was accepted with max_clients = 8"),
    }
    // The eight are still served.
    let a = clients[7].plan(&mug_query(5, 512, 4)).expect("served");
    assert_eq!(a.candidates.len(), 4);
    drop(clients);
    stop(d);
}

#[test]
fn without_a_daemon_the_client_says_how_to_start_one() {
    let service = unique_service("absent");
    let e = connect(&service, Duration::from_secs(1))
        .err()
        .expect("no daemon");
    assert!(matches!(e, ClientError::DaemonNotRunning { .. }), "{e:?}");
    assert!(e.to_string().contains("lhgd-daemon --config"), "{e}");
}

#[test]
fn a_client_killed_mid_request_does_not_disturb_the_others() {
    let (_dir, d) = start("dying", &[], &[]);
    for round in 0..3 {
        let mut hanger = std::process::Command::new(CLIENT)
            .args(client_args(&d.service, "send-and-hang", 1, 100 + round))
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        wait_for_stdout_line(&mut hanger, "sent", Duration::from_secs(60));
        hanger.kill().unwrap(); // SIGKILL, its request possibly in a batch
        hanger.wait().unwrap();
    }
    let (status, out, err) = run_client(
        Path::new(CLIENT),
        &client_args(&d.service, "valid", 10, 7),
        Duration::from_secs(120),
    );
    assert!(status.success(), "{out}\n{err}");
    assert_eq!(summary(&out)["ok"], 10, "{out}");
    let log = stop(d);
    assert!(!log.contains("panicked"), "{log}");
}

#[test]
fn a_second_daemon_on_the_same_service_refuses_to_start() {
    let (dir, d) = start("twice", &[], &[]);
    let config = dir.path().join(format!("{}.toml", d.service.replace('/', "_")));
    let out = std::process::Command::new(DAEMON)
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(lhgd_daemon::EX_UNAVAILABLE as i32),
        "{err}"
    );
    assert!(err.contains("already serves"), "{err}");
    assert!(err.contains(&d.pid().to_string()), "{err}");
    stop(d);
}

#[test]
fn after_sigkill_a_restarted_daemon_serves_again_and_clients_see_it_gone() {
    let (dir, mut d) = start("crash", &[], &[]);
    let service = d.service.clone();
    let mut client = connect(&service, Duration::from_secs(30)).unwrap();
    client
        .plan(&mug_query(1, 512, 4))
        .expect("served before the crash");
    d.child.kill().unwrap(); // SIGKILL: no cleanup at all
    d.child.wait().unwrap();
    let t = Instant::now();
    match client.plan(&mug_query(2, 512, 4)) {
        Err(ClientError::DaemonGone { .. }) => {}
        other => panic!("expected DaemonGone, got {other:?}"),
    }
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "took {:?} to notice",
        t.elapsed()
    );
    let config = dir.path().join(format!("{}.toml", service.replace('/', "_")));
    let restarted = DaemonProcess::start(Path::new(DAEMON), &config, &service, &[], READY);
    assert!(restarted.log_text().contains("ready"));
    client.reconnect().expect("reconnects to the restarted daemon");
    let a = client
        .plan(&mug_query(3, 512, 4))
        .expect("served after the restart");
    assert_eq!(a.candidates.len(), 4);
    drop(client);
    stop(restarted);
}

/// Two clients submit at once (so their requests usually share a batch):
/// the one whose request meets the injected panic gets `Internal`, the other
/// gets exactly the answer its request gets alone.
fn a_panic_stays_its_requests_own(tag: &str, flag: &str) -> String {
    let (_dir, d) = start(tag, &[], &[flag, "666"]);
    let a = connect(&d.service, Duration::from_secs(30)).unwrap();
    let b = connect(&d.service, Duration::from_secs(30)).unwrap();
    let good = mug_query(667, 512, 4);
    let alone = b.plan(&good).expect("a request without the fault is served");
    for _ in 0..3 {
        let bad = a.submit(&mug_query(666, 512, 4)).unwrap();
        let mate = b.submit(&good).unwrap();
        match bad.wait(&a) {
            Err(ClientError::Rejected { status, .. }) => assert_eq!(status, lhgd_client::Status::Internal),
            other => panic!("expected Internal, got {other:?}"),
        }
        let got = mate.wait(&b).expect("the batch mate is answered");
        assert_eq!(
            got.candidates, alone.candidates,
            "the batch mate's answer changed"
        );
    }
    drop((a, b));
    let log = stop(d);
    assert!(log.contains("internal=3"), "{log}");
    log
}

#[test]
fn a_panic_escaping_the_pipeline_answers_only_its_request_internal() {
    let log = a_panic_stays_its_requests_own("panic", "--inject-panic-seed");
    assert!(
        log.contains("re-planning each request of the batch alone"),
        "{log}"
    );
}

#[test]
fn a_panic_in_one_requests_gdc_answers_only_that_request_internal() {
    let log = a_panic_stays_its_requests_own("gdcpanic", "--inject-gdc-panic-seed");
    assert!(
        !log.contains("re-planning"),
        "the pipeline itself contains it: {log}"
    );
    assert!(log.contains("panic in this request's GDC"), "{log}");
}

#[test]
fn an_unknown_listener_id_is_rejected_and_its_answer_still_wakes_the_client() {
    let (_dir, d) = start("listener", &[], &[]);
    let client = connect(&d.service, Duration::from_secs(30)).unwrap();
    // A bystander's listener on the clients' wake-up service: the rejection
    // of an unknown id must wake every listener (that is how its sender is
    // woken at all), so this one sees an event.
    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let bystander = node
        .service_builder(&ServiceName::new(&ServiceNames::new(&d.service).wake_clients).unwrap())
        .event()
        .open()
        .unwrap()
        .listener_builder()
        .create()
        .unwrap();
    while bystander.try_wait(|_| {}).unwrap() > 0 {}
    let q = mug_query(5, 512, 4);
    let mut h = q.header(99).unwrap();
    h.set_listener(0x000b_ad1d);
    let r = client.send_header(h, &q.cloud).expect("an answer, not a timeout");
    assert_eq!(
        r.status(),
        Some(lhgd_client::Status::BadParameter),
        "{}",
        r.message()
    );
    assert!(r.message().contains("listener_id"), "{}", r.message());
    // The wake-up follows the answer, which the client may find first: wait
    // for it, bounded.
    assert!(
        bystander.timed_wait(|_| {}, Duration::from_secs(10)).unwrap() > 0,
        "the rejection of an unknown listener id woke no listener"
    );
    // A known id wakes its own listener only: the bystander stays asleep.
    client.plan(&q).expect("a valid request is served");
    assert_eq!(
        bystander.try_wait(|_| {}).unwrap(),
        0,
        "a targeted wake-up reached a bystander"
    );
    // Release every port first: stop() checks that no service is left behind.
    drop(bystander);
    drop(node);
    drop(client);
    stop(d);
}

#[test]
fn the_same_seed_gives_the_same_goal_poses_through_the_daemon() {
    let (_dir, d) = start("seed", &[], &[]);
    let client = connect(&d.service, Duration::from_secs(30)).unwrap();
    let q = mug_query(42, 512, 4);
    let a = client.plan(&q).unwrap();
    let b = client.plan(&q).unwrap();
    assert_eq!(a.candidates, b.candidates);
    // The zero-copy form: the cloud written straight into shared memory.
    let mut loan = client.loan(q.cloud.len()).unwrap();
    loan.points_mut().copy_from_slice(&q.cloud);
    let spec = lhgd_client::GoalQuery {
        cloud: vec![],
        ..q.clone()
    };
    let c = client.send_loan(loan, &spec).unwrap();
    assert_eq!(a.candidates, c.candidates);
    drop(client);
    stop(d);
}
