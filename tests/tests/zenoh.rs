//! The Zenoh path as real processes on the loopback interface: a daemon, an
//! `lhgd-gateway` in front of it, and clients over both transports.
//!
//! - the same query gets the same answer (bit for bit) over iceoryx2 and Zenoh;
//! - every malformed request gets over Zenoh the status it gets locally,
//!   and malformed frames get theirs from the gateway;
//! - a gateway or daemon that dies gives a clear error, and service resumes
//!   after the restart; a request past its timeout ends in time;
//! - the gateway's sockets are all on loopback (no multicast scouting).
//!
//! Every wait has a timeout; nothing sleeps hoping for an event.

use std::path::Path;
use std::time::{Duration, Instant};

use lhgd_client::{Client, ClientConfig, ClientError, GoalAnswer, Transport, ZenohEndpoint};
use lhgd_shared::wire::{GoalResponse, RequestHeader};
use lhgd_shared::{Status, WIRE_VERSION, frame};
use lhgd_tests::clients::{Malformation, mug_query};
use lhgd_tests::harness::{
    DaemonProcess, free_loopback_locator, small_config, start_gateway, unique_service,
};
use zenoh::Wait;

const DAEMON: &str = env!("CARGO_BIN_EXE_lhgd-test-daemon");
const GATEWAY: &str = env!("CARGO_BIN_EXE_lhgd-test-gateway");
const READY: Duration = Duration::from_secs(60);

struct Site {
    dir: tempfile::TempDir,
    daemon: Option<DaemonProcess>,
    gateway: Option<DaemonProcess>,
    service: String,
    key: String,
    locator: String,
}

impl Site {
    fn start(tag: &str) -> Site {
        let dir = tempfile::tempdir().unwrap();
        let service = unique_service(tag);
        let key = format!("lhgd-test/{}/{tag}/goal_pose", std::process::id());
        let locator = free_loopback_locator();
        let mut site = Site {
            dir,
            daemon: None,
            gateway: None,
            service,
            key,
            locator,
        };
        site.start_daemon();
        site.start_gateway();
        site
    }

    fn start_daemon(&mut self) {
        let config = small_config(self.dir.path(), &self.service, &[]);
        self.daemon = Some(DaemonProcess::start(
            Path::new(DAEMON),
            &config,
            &self.service,
            &[],
            READY,
        ));
    }

    fn start_gateway(&mut self) {
        self.gateway = Some(start_gateway(
            Path::new(GATEWAY),
            &self.service,
            &self.key,
            &self.locator,
            &["--workers", "2"],
            READY,
        ));
    }

    fn kill(slot: &mut Option<DaemonProcess>) {
        let mut p = slot.take().expect("running");
        p.child.kill().unwrap(); // SIGKILL: no cleanup at all
        p.child.wait().unwrap();
    }

    fn endpoint(&self) -> ZenohEndpoint {
        ZenohEndpoint::new(&self.key, &self.locator)
    }

    fn remote(&self) -> Result<Client, ClientError> {
        Client::connect(&ClientConfig {
            timeout: Duration::from_secs(30),
            max_points: 4096,
            transport: Transport::Zenoh(self.endpoint()),
            ..ClientConfig::default()
        })
    }

    fn local(&self) -> Client {
        Client::connect(&ClientConfig {
            service: self.service.clone(),
            timeout: Duration::from_secs(30),
            max_points: 4096,
            ..ClientConfig::default()
        })
        .expect("the local daemon serves")
    }

    fn gateway_log(&self) -> String {
        self.gateway.as_ref().map(|g| g.log_text()).unwrap_or_default()
    }
}

/// A candidate's fields as bits: goal, ΔT, C_GDC, overlap, iterations, hook.
type CandidateBits = ([u32; 7], [u32; 7], u32, bool, u16, u8);

/// What the daemon decided (not when it took how long).
fn decision(a: &GoalAnswer) -> (Vec<CandidateBits>, Option<(u8, String)>) {
    let poses: Vec<_> = a
        .candidates
        .iter()
        .map(|c| {
            (
                c.goal.map(f32::to_bits),
                c.delta.map(f32::to_bits),
                c.c_gdc.to_bits(),
                c.overlap,
                c.iterations,
                c.hook,
            )
        })
        .collect();
    (poses, a.hook.clone())
}

#[test]
fn over_zenoh_a_query_gets_the_local_answer_bit_for_bit() {
    let site = Site::start("same");
    let local = site.local();
    let remote = site
        .remote()
        .unwrap_or_else(|e| panic!("{e}\n{}", site.gateway_log()));
    for seed in [1, 2, 3, 6] {
        let q = mug_query(seed, 1024, 8);
        let a = local.plan(&q).unwrap();
        let b = remote
            .plan(&q)
            .unwrap_or_else(|e| panic!("{e}\n{}", site.gateway_log()));
        assert_eq!(a.candidates.len(), 8);
        assert_eq!(decision(&a), decision(&b), "seed {seed}");
    }
    // The zero-copy loan API works unchanged over Zenoh (a heap buffer).
    let q = mug_query(4, 600, 4);
    let mut loan = remote.loan(q.cloud.len()).unwrap();
    loan.points_mut().copy_from_slice(&q.cloud);
    let via_loan = remote
        .send_loan(
            loan,
            &lhgd_client::GoalQuery {
                cloud: vec![],
                ..q.clone()
            },
        )
        .unwrap();
    assert_eq!(decision(&via_loan), decision(&local.plan(&q).unwrap()));
}

#[test]
fn over_zenoh_every_malformed_request_gets_the_status_it_gets_locally() {
    let site = Site::start("malformed");
    let local = site.local();
    let remote = site.remote().unwrap();
    let q = mug_query(5, 1024, 4);
    for (i, m) in Malformation::ALL.into_iter().enumerate() {
        let (h, cloud) = m.apply(&q, 1000 + i as u64);
        let r = remote.send_header(h, &cloud).unwrap();
        assert_eq!(r.request_id, 1000 + i as u64, "{m:?}");
        if m == Malformation::UnknownListener {
            // A remote peer cannot name a local listener: the gateway always
            // sends its own, so the otherwise valid request is served.
            assert_eq!(r.status(), Some(Status::Ok), "{m:?}: {}", r.message());
            continue;
        }
        assert_eq!(r.status(), Some(m.expected()), "{m:?}: {}", r.message());
        let l = local.send_header(h, &cloud).unwrap();
        assert_eq!(r.status, l.status, "{m:?}");
        // The gateway answers a foreign version itself (it cannot know
        // that version's layout); all else is the daemon's own message.
        let message = |r: &GoalResponse| r.message().replace("this gateway", "this daemon");
        assert_eq!(message(&r), message(&l), "{m:?}");
    }

    // Frames no client library would send, straight on a Zenoh session.
    let session = raw_session(&site);
    let ask = |payload: Vec<u8>| -> GoalResponse {
        let replies = session
            .get(site.key.as_str())
            .payload(payload)
            .timeout(Duration::from_secs(30))
            .wait()
            .unwrap();
        let reply = replies.recv().expect("the gateway answers every frame");
        frame::decode_response(&reply.result().unwrap().payload().to_bytes()).unwrap()
    };
    let good = frame::encode_request(&q.header(7).unwrap(), &q.cloud);
    let r = ask(good[..1500].to_vec());
    assert_eq!(r.status(), Some(Status::BadParameter));
    assert_eq!(r.request_id, 7, "the id is read from a cut frame");
    assert!(r.message().contains("1968-byte header"), "{}", r.message());
    let r = ask(good[..good.len() - 7].to_vec());
    assert_eq!(r.status(), Some(Status::BadParameter));
    assert!(r.message().contains("whole 12-byte points"), "{}", r.message());
    assert_eq!(ask(Vec::new()).status(), Some(Status::BadParameter));
    let mut foreign = RequestHeader {
        version: WIRE_VERSION + 1,
        ..q.header(8).unwrap()
    };
    let r = ask(frame::encode_request(&foreign, &q.cloud));
    assert_eq!(r.status(), Some(Status::VersionMismatch));
    assert!(r.message().contains("rebuild the client"), "{}", r.message());
    foreign.version = WIRE_VERSION;
    let r = ask(frame::encode_request(&foreign, &vec![q.cloud[0]; 20_000]));
    assert_eq!(r.status(), Some(Status::TooLarge), "{}", r.message());
    // After all that, a good request is served.
    assert_eq!(ask(good).status(), Some(Status::Ok));
}

/// A client-mode Zenoh session to the site's gateway, nothing else.
fn raw_session(site: &Site) -> zenoh::Session {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"client\"").unwrap();
    c.insert_json5("connect/endpoints", &format!("[\"{}\"]", site.locator))
        .unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    zenoh::open(c).wait().unwrap()
}

#[test]
fn a_dead_daemon_or_gateway_gives_a_clear_error_and_service_resumes_after_restart() {
    let mut site = Site::start("restart");
    let mut remote = site.remote().unwrap();
    remote.plan(&mug_query(1, 512, 4)).expect("served");

    // The daemon dies: the remote client is told so, and the gateway
    // reaches the restarted daemon by itself (no reconnect needed).
    Site::kill(&mut site.daemon);
    let t = Instant::now();
    match remote.plan(&mug_query(2, 512, 4)) {
        Err(e @ ClientError::DaemonGone { .. }) => {
            assert!(e.to_string().contains("gateway"), "{e}");
            assert!(e.is_transient());
        }
        other => panic!("expected DaemonGone, got {other:?}"),
    }
    assert!(t.elapsed() < Duration::from_secs(10), "took {:?}", t.elapsed());
    site.start_daemon();
    let a = remote
        .plan(&mug_query(3, 512, 4))
        .unwrap_or_else(|e| panic!("{e}\n{}", site.gateway_log()));
    assert_eq!(a.candidates.len(), 4);

    // The gateway dies: the next request says so at once.
    Site::kill(&mut site.gateway);
    let t = Instant::now();
    match remote.plan(&mug_query(4, 512, 4)) {
        Err(e @ ClientError::GatewayGone { .. }) => assert!(e.to_string().contains(&site.key), "{e}"),
        other => panic!("expected GatewayGone, got {other:?}"),
    }
    assert!(t.elapsed() < Duration::from_secs(10), "took {:?}", t.elapsed());
    match remote.reconnect() {
        Err(e @ ClientError::GatewayUnreachable { .. }) => {
            assert!(e.to_string().contains(&site.locator), "{e}")
        }
        other => panic!("expected GatewayUnreachable, got {:?}", other.err()),
    }
    site.start_gateway();
    remote.reconnect().expect("reconnects to the restarted gateway");
    let a = remote
        .plan(&mug_query(5, 512, 4))
        .expect("served after the restart");
    assert_eq!(a.candidates.len(), 4);
}

#[test]
fn a_remote_request_past_its_timeout_ends_in_time_and_the_gateway_serves_on() {
    let site = Site::start("timeout");
    let hurried = Client::connect(&ClientConfig {
        timeout: Duration::from_millis(3),
        transport: Transport::Zenoh(site.endpoint()),
        ..ClientConfig::default()
    })
    .unwrap();
    let t = Instant::now();
    match hurried.plan(&mug_query(6, 1024, 8)) {
        // The client gave up, or the daemon saw the deadline pass first.
        Err(ClientError::Timeout { .. }) => {}
        Err(ClientError::Rejected { status, .. }) => assert_eq!(status, Status::DeadlineExceeded),
        other => panic!("expected a timeout, got {other:?}"),
    }
    // A bound only a hang exceeds: a loaded 2-core machine (an evaluation
    // beside the test run) once took 5.3 s to start the session and answer.
    assert!(t.elapsed() < Duration::from_secs(20), "took {:?}", t.elapsed());
    // The late answer is dropped, not delivered to the next request.
    let a = site.remote().unwrap().plan(&mug_query(7, 512, 4)).unwrap();
    assert_eq!(a.candidates.len(), 4);
}

#[test]
fn connecting_where_no_gateway_serves_says_what_is_missing() {
    let site = Site::start("connect");
    // Nothing listens on this port.
    let nowhere = ZenohEndpoint::new(&site.key, &free_loopback_locator());
    let cfg = |endpoint| ClientConfig {
        timeout: Duration::from_secs(5),
        transport: Transport::Zenoh(endpoint),
        ..ClientConfig::default()
    };
    match Client::connect(&cfg(nowhere)) {
        Err(e @ ClientError::GatewayUnreachable { .. }) => {
            assert!(e.to_string().contains("start `lhgd-gateway`"), "{e}")
        }
        other => panic!("expected GatewayUnreachable, got {:?}", other.err()),
    }
    // The gateway's peer answers, but not on this key.
    let wrong_key = ZenohEndpoint::new("lhgd-test/no/such/key", &site.locator);
    match Client::connect(&cfg(wrong_key)) {
        Err(e @ ClientError::NoGateway { .. }) => {
            assert!(e.to_string().contains("lhgd-test/no/such/key"), "{e}")
        }
        other => panic!("expected NoGateway, got {:?}", other.err()),
    }
    let bad = ZenohEndpoint::new("lhgd/**/bad key?", &site.locator);
    assert!(matches!(
        Client::connect(&cfg(bad)),
        Err(ClientError::GatewayUnreachable { .. })
    ));
}

#[test]
fn the_gateway_opens_sockets_on_loopback_only() {
    let site = Site::start("loopback");
    // Make it connect to the daemon and serve once, so every socket exists.
    site.remote().unwrap().plan(&mug_query(1, 512, 2)).unwrap();
    let pid = site.gateway.as_ref().unwrap().pid();
    let inodes = socket_inodes(pid);
    assert!(!inodes.is_empty(), "the gateway has no sockets at all?");
    let mut inet = 0;
    for table in ["tcp", "tcp6", "udp", "udp6"] {
        let text = std::fs::read_to_string(format!("/proc/{pid}/net/{table}")).unwrap_or_default();
        for line in text.lines().skip(1) {
            let cols: Vec<&str> = line.split_whitespace().collect();
            let (Some(local), Some(inode)) = (cols.get(1), cols.get(9)) else {
                continue;
            };
            if !inodes.contains(&inode.to_string()) {
                continue;
            }
            inet += 1;
            let addr = local.split(':').next().unwrap();
            let loopback = addr == "0100007F" || addr == "00000000000000000000000001000000";
            assert!(loopback, "{table} socket bound to {local} (not loopback)");
        }
    }
    assert!(inet >= 1, "the gateway's listening socket was not found");
}

/// The inodes of the sockets among `pid`'s open files.
fn socket_inodes(pid: u32) -> Vec<String> {
    std::fs::read_dir(format!("/proc/{pid}/fd"))
        .unwrap()
        .filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
        .filter_map(|l| {
            let s = l.to_string_lossy().into_owned();
            s.strip_prefix("socket:[")?.strip_suffix(']').map(str::to_string)
        })
        .collect()
}
