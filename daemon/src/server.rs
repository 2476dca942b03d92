//! The serving loop: iceoryx2 services, the WaitSet, batching, answers,
//! shutdown (DESIGN §10).
//!
//! One thread owns every iceoryx2 port (ipc ports are not `Send`); the
//! pipeline parallelises inside a batch with rayon. The loop sleeps in a
//! WaitSet on two attachments — the clients' wake-up event and a 1 s
//! housekeeping tick — so an idle daemon uses no CPU, and SIGINT/SIGTERM end
//! the wait (iceoryx2's signal handling), after which queued requests are
//! still answered.
//!
//! Invariants a change must keep:
//! - every received request gets exactly one response (answer or status),
//!   unless its client is gone;
//! - a request's answer depends on that request alone: a malformed,
//!   extreme, failing or panicking batch mate never changes it (the
//!   pipeline isolates each query per stage; a panic that escapes it makes
//!   the daemon re-plan every query of the batch alone);
//! - the queue never exceeds `batching.queue_bound`: beyond it, `Busy`;
//! - `Stats::sent` counts the responses actually delivered, per status.

use std::collections::{HashMap, VecDeque};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use lhgd_engine::pipeline::{GoalQuery, Pipeline, PlanError};
use lhgd_shared::Status;
use lhgd_shared::wire::{GoalResponse, Point, RequestHeader, ServiceNames, WireError};
use tracing::{debug, info, warn};

use crate::config::Config;
use crate::convert::{self, Defaults};

type Svc = ipc::Service;
type Active = ActiveRequest<Svc, [Point], RequestHeader, GoalResponse, ()>;

/// How often the loop wakes with no requests, to reclaim dead clients.
const HOUSEKEEPING: Duration = Duration::from_secs(1);
/// How long the daemon polls for a next request after answering (see `spin_for_next`).
const SPIN_AFTER_ANSWER: Duration = Duration::from_micros(50);
/// At most one log line per status and this interval (with a count of the rest).
const REJECT_LOG_INTERVAL: Duration = Duration::from_secs(1);

/// Hooks for test and benchmark harnesses; the shipped binary leaves them off
/// (it has no flag to set them).
#[derive(Debug, Clone, Copy, Default)]
pub struct TestHooks {
    /// Panic inside any `Pipeline::plan` call holding a request with this
    /// seed (outside the pipeline's own per-query guards).
    pub panic_on_seed: Option<u64>,
    /// Panic inside the GDC stage of a request with this seed (inside the
    /// pipeline, where each query is guarded on its own).
    pub panic_in_gdc_seed: Option<u64>,
    /// IPC-only benchmark mode: answer every decoded request with a fixed
    /// answer of K identity candidates instead of planning, to isolate the
    /// transport's cost. Never used in a served daemon.
    pub ipc_only: bool,
}

/// Why serving could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// An iceoryx2 failure; `source` is iceoryx2's own error.
    #[error("iceoryx2: {what}: {source}")]
    Iceoryx {
        what: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error(
        "iceoryx2: creating the request service `{service}`: {source} (a service of this name with other limits is still held by live clients: stop them, or change `service`)"
    )]
    ServiceLimits {
        service: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error(
        "another lhgd-daemon already serves `{service}` (pid {pids}); stop it, or set another `service` in the config"
    )]
    AlreadyServing { service: String, pids: String },
}

fn iox<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl Fn(E) -> ServeError {
    move |e| ServeError::Iceoryx {
        what,
        source: Box::new(e),
    }
}

/// Counters reported in the `metrics` lines and at shutdown (tests read them
/// from the log).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stats {
    pub received: u64,
    /// Responses delivered to their client, per status (index = wire code).
    pub sent: [u64; Status::ALL.len()],
    /// Requests whose client was gone before its response could be sent.
    pub clients_gone: u64,
    pub batches: u64,
    /// Batches where a panic escaped the pipeline and every query was re-planned alone.
    pub replanned_batches: u64,
    pub dead_nodes_cleaned: u64,
}

impl Stats {
    /// Responses delivered with status `s`.
    pub fn sent(&self, s: Status) -> u64 {
        self.sent[s.code() as usize]
    }

    /// Every delivered response.
    pub fn sent_total(&self) -> u64 {
        self.sent.iter().sum()
    }

    /// `Ok=12 Busy=3 …`: the non-zero per-status counts, in code order.
    pub fn by_status(&self) -> String {
        let parts: Vec<String> = Status::ALL
            .iter()
            .filter(|s| self.sent(**s) > 0)
            .map(|s| format!("{}={}", s.name(), self.sent(*s)))
            .collect();
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(" ")
        }
    }
}

/// How often a `metrics` line is logged while counters change.
const METRICS_INTERVAL: Duration = Duration::from_secs(10);

/// A request waiting for its batch.
struct Pending {
    active: Active,
    query: GoalQuery,
    request_id: u64,
    listener: u128,
    received: Instant,
}

/// What answering a request needs once its query has gone to the pipeline.
struct Reply {
    active: Active,
    request_id: u64,
    listener: u128,
    deadline: Option<Instant>,
    received: Instant,
}

impl Pending {
    /// Moves the query out (the pipeline takes a slice of queries; the cloud
    /// is not copied again) and keeps the rest for the answer.
    fn split(self) -> (GoalQuery, Reply) {
        let Pending {
            active,
            query,
            request_id,
            listener,
            received,
        } = self;
        let deadline = query.deadline;
        (
            query,
            Reply {
                active,
                request_id,
                listener,
                deadline,
                received,
            },
        )
    }
}

/// Rate-limits rejection logs: a flood of bad requests costs one line per second per status.
#[derive(Default)]
struct RejectLog {
    last: HashMap<Status, (Instant, u64)>,
}

impl RejectLog {
    fn log(&mut self, request_id: u64, status: Status, message: &str) {
        let now = Instant::now();
        let entry = self
            .last
            .entry(status)
            .or_insert((now - REJECT_LOG_INTERVAL * 2, 0));
        if now.duration_since(entry.0) >= REJECT_LOG_INTERVAL {
            let suppressed = entry.1;
            warn!(request_id, status = ?status, suppressed, "rejected: {message}");
            *entry = (now, 0);
        } else {
            entry.1 += 1;
        }
    }
}

/// The ports the loop uses besides the WaitSet's listener.
struct Ports {
    node: Node<Svc>,
    requests: iceoryx2::service::port_factory::request_response::PortFactory<
        Svc,
        [Point],
        RequestHeader,
        GoalResponse,
        (),
    >,
    server: Server<Svc, [Point], RequestHeader, GoalResponse, ()>,
    wake_clients: Notifier<Svc>,
}

/// The daemon: pipeline, configuration, queue, statistics.
pub struct Daemon {
    pipeline: Pipeline,
    config: Config,
    defaults: Defaults,
    hooks: HashMap<String, Vec<String>>,
    hooks_for_tests: TestHooks,
    queue: VecDeque<Pending>,
    rejects: RejectLog,
    pub stats: Stats,
    /// The counters at the last `metrics` line, and when it was written.
    metrics_logged: (Stats, Instant),
}

fn now_unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// A request's listener id must be 0 (wake every listener) or the id of a
/// live listener of the `wake_clients` service: a wrong id would leave its
/// client unwoken, finding its answer only by polling.
fn check_listener(ports: &Ports, listener: u128) -> Result<(), WireError> {
    if listener == 0 {
        return Ok(());
    }
    let mut found = false;
    ports.wake_clients.for_each_listener(|_, details| {
        if details.listener_id.value() == listener {
            found = true;
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    if found {
        Ok(())
    } else {
        Err(WireError {
            status: Status::BadParameter,
            message: format!(
                "listener_id {listener:#x} is no live listener of the wake_clients service: send your listener's id, or 0"
            ),
        })
    }
}

fn service_name(s: &str) -> Result<ServiceName, ServeError> {
    ServiceName::new(s).map_err(iox("service name"))
}

impl Daemon {
    pub fn new(pipeline: Pipeline, config: Config, hooks_for_tests: TestHooks) -> Daemon {
        // From the racks the pipeline serves, not the asset library: a rack
        // the config names by path (a user's import) is not in the library,
        // and its answers would name no hook.
        let hooks = pipeline
            .racks()
            .iter()
            .filter_map(|id| pipeline.served_rack(id))
            .map(|r| {
                (
                    r.meta.id.clone(),
                    r.hooks.iter().map(|h| h.label.clone()).collect(),
                )
            })
            .collect();
        let defaults = Defaults {
            k: config.request.default_k,
            steps: config.diffusion.steps,
        };
        Daemon {
            pipeline,
            config,
            defaults,
            hooks,
            hooks_for_tests,
            queue: VecDeque::new(),
            rejects: RejectLog::default(),
            stats: Stats::default(),
            metrics_logged: (Stats::default(), Instant::now()),
        }
    }

    /// Creates the services (after cleaning a crashed daemon's leftovers).
    fn open(&self) -> Result<(Ports, Listener<Svc>), ServeError> {
        let c = &self.config;
        let names = ServiceNames::new(&c.service);
        let node = NodeBuilder::new()
            .name(&NodeName::new(&names.daemon_node).map_err(iox("node name"))?)
            .create::<Svc>()
            .map_err(iox("creating the node"))?;
        // A daemon killed with SIGKILL leaves its node and services behind;
        // removing dead nodes removes services nobody else holds.
        let cleaned = node.try_cleanup_dead_nodes();
        if cleaned.cleanups > 0 {
            info!(
                nodes = cleaned.cleanups,
                "removed stale iceoryx2 resources of dead processes"
            );
        }
        let live = self.serving_pids(&node);
        if !live.is_empty() {
            return Err(ServeError::AlreadyServing {
                service: c.service.clone(),
                pids: live,
            });
        }
        let i = &c.iceoryx2;
        let max_nodes = i.max_nodes;
        // open_or_create: after a crash, clients still attached keep the old
        // services alive; this daemon takes them over (same layout and limits).
        let requests = node
            .service_builder(&service_name(&names.requests)?)
            .request_response::<[Point], GoalResponse>()
            .request_user_header::<RequestHeader>()
            .max_clients(i.max_clients)
            .max_servers(1)
            .max_nodes(max_nodes)
            .max_active_requests_per_client(i.max_active_requests_per_client)
            .max_loaned_requests(1)
            .max_response_buffer_size(i.max_active_requests_per_client)
            .enable_fire_and_forget_requests(false)
            .open_or_create()
            .map_err(|e| ServeError::ServiceLimits {
                service: c.service.clone(),
                source: Box::new(e),
            })?;
        // max_servers = 1: a daemon racing this one to start loses here.
        let server = requests
            .server_builder()
            .create()
            .map_err(|e| ServeError::AlreadyServing {
                service: format!("{} ({e:?})", c.service),
                pids: self.serving_pids(&node),
            })?;
        let wake_daemon = node
            .service_builder(&service_name(&names.wake_daemon)?)
            .event()
            .max_notifiers(i.max_clients)
            .max_listeners(1)
            .max_nodes(max_nodes)
            .open_or_create()
            .map_err(iox("creating the wake-up event service"))?;
        let listener = wake_daemon
            .listener_builder()
            .create()
            .map_err(iox("creating the listener"))?;
        let wake_clients = node
            .service_builder(&service_name(&names.wake_clients)?)
            .event()
            .max_notifiers(1)
            .max_listeners(i.max_clients)
            .max_nodes(max_nodes)
            .open_or_create()
            .map_err(iox("creating the client event service"))?
            .notifier_builder()
            .create()
            .map_err(iox("creating the notifier"))?;
        Ok((
            Ports {
                node,
                requests,
                server,
                wake_clients,
            },
            listener,
        ))
    }

    /// Process ids of live daemons (other than this one).
    fn serving_pids(&self, node: &Node<Svc>) -> String {
        let names = ServiceNames::new(&self.config.service);
        let me = std::process::id();
        let mut pids = Vec::new();
        let _ = Node::<Svc>::list(node.config(), |state| {
            if let NodeState::Alive(view) = state
                && let Some(details) = view.details()
                && details.name().as_str() == names.daemon_node
                && let Ok(pid) = view.id().pid::<Svc>()
            {
                let pid = pid.value() as u32;
                if pid != me {
                    pids.push(pid.to_string());
                }
            }
            CallbackProgression::Continue
        });
        pids.join(", ")
    }

    /// Serves until SIGINT or SIGTERM; `ready` is called once the services exist.
    pub fn serve(&mut self, ready: impl FnOnce()) -> Result<Stats, ServeError> {
        let (ports, listener) = self.open()?;
        let waitset = WaitSetBuilder::new()
            .create::<Svc>()
            .map_err(iox("creating the WaitSet"))?;
        let wake = waitset
            .attach_notification(&listener)
            .map_err(iox("attaching the listener"))?;
        let tick = waitset
            .attach_interval(HOUSEKEEPING)
            .map_err(iox("attaching the housekeeping tick"))?;
        ready();
        let max_wait = Duration::from_micros(self.config.batching.max_wait_us);
        loop {
            let mut housekeeping = false;
            let run = waitset
                .wait_and_process_once(|id| {
                    if id.has_event_from(&tick) {
                        housekeeping = true;
                    } else if id.has_event_from(&wake) {
                        // Wake-ups carry no data: drain them, the requests are in the server.
                        let _ = listener.try_wait(|_| {});
                    }
                    CallbackProgression::Continue
                })
                .map_err(iox("waiting"))?;
            if matches!(
                run,
                WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
            ) {
                break;
            }
            self.intake(&ports)?;
            let tg = Instant::now();
            self.gather(&ports, max_wait)?;
            debug!(
                gather_us = tg.elapsed().as_micros() as u64,
                queued = self.queue.len(),
                clients = ports.requests.dynamic_config().number_of_clients(),
                "gathered"
            );
            while !self.queue.is_empty() {
                self.run_batch(&ports);
                self.intake(&ports)?;
                if self.queue.is_empty() {
                    self.spin_for_next(&ports)?;
                }
            }
            if housekeeping {
                let cleaned = ports.node.try_cleanup_dead_nodes();
                if cleaned.cleanups > 0 {
                    self.stats.dead_nodes_cleaned += cleaned.cleanups;
                    info!(nodes = cleaned.cleanups, "reclaimed resources of dead clients");
                }
                self.log_metrics(false);
            }
        }
        self.shutdown(&ports)?;
        drop(wake);
        drop(tick);
        Ok(self.stats)
    }

    /// Right after answering, poll the server for [`SPIN_AFTER_ANSWER`]
    /// before sleeping: a client in a tight loop sends its next request
    /// within microseconds, and a WaitSet wake-up costs tens of them. The
    /// daemon spins only here — never while computing, never when idle for
    /// longer than this window — so an idle daemon stays at ≈ 0 % CPU.
    fn spin_for_next(&mut self, ports: &Ports) -> Result<(), ServeError> {
        let until = Instant::now() + SPIN_AFTER_ANSWER;
        while self.queue.is_empty() && Instant::now() < until {
            std::hint::spin_loop();
            self.intake(ports)?;
        }
        Ok(())
    }

    /// The batching window: while fewer requests are queued than clients are
    /// connected (and fewer than `max_batch`), wait up to `max_wait` for the
    /// others to join. A lone client never waits. The window polls the
    /// server every 20 µs instead of sleeping on the listener, whose timed
    /// wait overshoots sub-millisecond timeouts by ~8 ms here (measured).
    fn gather(&mut self, ports: &Ports, max_wait: Duration) -> Result<(), ServeError> {
        let max_batch = self.config.batching.max_batch;
        let until = Instant::now() + max_wait;
        while !self.queue.is_empty()
            && self.queue.len() < max_batch
            && self.queue.len() < ports.requests.dynamic_config().number_of_clients()
            && Instant::now() < until
        {
            if ports.server.has_requests().map_err(iox("polling"))? {
                self.intake(ports)?;
            } else {
                std::thread::sleep(Duration::from_micros(20));
            }
        }
        Ok(())
    }

    /// One `metrics` line with every counter, at most every
    /// [`METRICS_INTERVAL`] and only when something changed (`force`: now).
    pub fn log_metrics(&mut self, force: bool) {
        let (last, at) = self.metrics_logged;
        if !force && (last == self.stats || at.elapsed() < METRICS_INTERVAL) {
            return;
        }
        let s = &self.stats;
        info!(
            received = s.received,
            sent = s.sent_total(),
            answered = s.sent(Status::Ok),
            internal = s.sent(Status::Internal),
            clients_gone = s.clients_gone,
            batches = s.batches,
            replanned_batches = s.replanned_batches,
            queued = self.queue.len(),
            by_status = %s.by_status(),
            "metrics"
        );
        self.metrics_logged = (self.stats, Instant::now());
    }

    /// Signal received: finish what is queued, refuse what arrives, leave.
    fn shutdown(&mut self, ports: &Ports) -> Result<(), ServeError> {
        info!(
            queued = self.queue.len(),
            "termination requested: finishing queued requests"
        );
        while !self.queue.is_empty() {
            self.run_batch(ports);
        }
        while let Some(active) = ports.server.receive().map_err(iox("receiving"))? {
            let h = *active.user_header();
            self.stats.received += 1;
            self.send(
                ports,
                active,
                h.listener(),
                convert::error_response(h.request_id, Status::ShuttingDown, "the daemon is shutting down"),
            );
        }
        Ok(())
    }

    /// Moves every received request into the queue, or answers it now when
    /// it is malformed or the queue is full.
    fn intake(&mut self, ports: &Ports) -> Result<(), ServeError> {
        while let Some(active) = ports.server.receive().map_err(iox("receiving"))? {
            self.stats.received += 1;
            let received = Instant::now();
            let h = *active.user_header();
            let listener = h.listener();
            let decoded = check_listener(ports, listener)
                .and_then(|()| h.decode(active.payload(), self.config.request.max_points))
                .and_then(|d| convert::to_query(&d, self.defaults, received, now_unix_ns()));
            let query = match decoded {
                Ok(q) => q,
                Err(WireError { status, message }) => {
                    self.rejects.log(h.request_id, status, &message);
                    // An unknown listener id cannot be woken by id: wake every
                    // listener for this one answer, so it still arrives at once.
                    let wake = if status == Status::BadParameter && check_listener(ports, listener).is_err() {
                        0
                    } else {
                        listener
                    };
                    self.send(
                        ports,
                        active,
                        wake,
                        convert::error_response(h.request_id, status, &message),
                    );
                    continue;
                }
            };
            if self.queue.len() >= self.config.batching.queue_bound {
                self.rejects.log(h.request_id, Status::Busy, "queue full");
                let msg = format!("{} requests queued (batching.queue_bound)", self.queue.len());
                self.send(
                    ports,
                    active,
                    listener,
                    convert::error_response(h.request_id, Status::Busy, &msg),
                );
                continue;
            }
            self.queue.push_back(Pending {
                active,
                query,
                request_id: h.request_id,
                listener,
                received,
            });
        }
        Ok(())
    }

    /// Plans up to `max_batch` queued requests in one pipeline call and answers each.
    fn run_batch(&mut self, ports: &Ports) {
        let n = self.queue.len().min(self.config.batching.max_batch);
        let mut batch: Vec<Pending> = Vec::with_capacity(n);
        let now = Instant::now();
        let taken: Vec<Pending> = self.queue.drain(..n).collect();
        for p in taken {
            if !p.active.is_connected() {
                // The client left (killed, or timed out and dropped its request).
                self.stats.clients_gone += 1;
                debug!(request_id = p.request_id, "client gone before its batch; skipped");
                continue;
            }
            if p.query.deadline.is_some_and(|d| d <= now) {
                let r = convert::error_response(
                    p.request_id,
                    Status::DeadlineExceeded,
                    "deadline passed while queued",
                );
                self.send(ports, p.active, p.listener, r);
                continue;
            }
            batch.push(p);
        }
        if batch.is_empty() {
            return;
        }
        self.stats.batches += 1;
        let started = Instant::now();
        let size = batch.len() as u32;
        let (queries, replies): (Vec<GoalQuery>, Vec<Reply>) = batch.into_iter().map(Pending::split).unzip();
        let pipeline = &self.pipeline;
        let faults = self.hooks_for_tests;
        if self.hooks_for_tests.ipc_only {
            for (p, q) in replies.into_iter().zip(&queries) {
                let mut r = convert::error_response(p.request_id, Status::Ok, "");
                r.count = q.k.min(r.candidates.len()) as u16;
                r.timings.batch_size = size;
                r.timings.total_us = p.received.elapsed().as_micros() as u32;
                self.send(ports, p.active, p.listener, r);
            }
            return;
        }
        let guarded = |qs: &[GoalQuery]| {
            catch_unwind(AssertUnwindSafe(|| {
                if let Some(seed) = faults.panic_on_seed
                    && qs.iter().any(|q| q.seed == seed)
                {
                    panic!("injected fault: a request with seed {seed} is in this batch");
                }
                pipeline.plan(qs)
            }))
        };
        let results = match guarded(&queries) {
            Ok(r) => r,
            Err(_) => {
                // The pipeline guards each query's stages; a panic that still
                // escaped it is a bug somewhere shared. Re-plan every query
                // alone (the answers equal the batched ones bit for bit), so
                // only the query that meets the bug is answered `Internal`.
                self.stats.replanned_batches += 1;
                warn!(
                    batch = size,
                    "a panic escaped the pipeline; re-planning each request of the batch alone"
                );
                queries
                    .iter()
                    .map(|q| match guarded(std::slice::from_ref(q)) {
                        Ok(mut r) => r
                            .pop()
                            .unwrap_or_else(|| Err(PlanError::Internal("no answer".into()))),
                        Err(_) => Err(PlanError::Internal(
                            "a panic inside the daemon while planning this request (logged)".into(),
                        )),
                    })
                    .collect()
            }
        };
        let done = Instant::now();
        for ((p, q), result) in replies.into_iter().zip(&queries).zip(results) {
            let mut r = match &result {
                Ok(a) => {
                    let hooks = self.hooks.get(&q.rack).map_or(&[][..], Vec::as_slice);
                    convert::answer_response(p.request_id, a, hooks)
                }
                Err(e) => {
                    if e.status() == Status::Internal {
                        warn!(request_id = p.request_id, "internal error (a bug): {e}");
                    } else {
                        self.rejects.log(p.request_id, e.status(), &e.to_string());
                    }
                    convert::plan_error_response(p.request_id, e)
                }
            };
            if result.is_ok() && p.deadline.is_some_and(|d| d <= done) {
                r = convert::error_response(
                    p.request_id,
                    Status::DeadlineExceeded,
                    "deadline passed while planning",
                );
            }
            let us = |d: Duration| d.as_micros().min(u32::MAX as u128) as u32;
            r.timings.queue_us = us(started.duration_since(p.received));
            r.timings.total_us = us(p.received.elapsed());
            r.timings.batch_size = size;
            self.send(ports, p.active, p.listener, r);
        }
    }

    /// Sends one response and wakes its client; a vanished client is counted, not an error.
    fn send(&mut self, ports: &Ports, active: Active, listener: u128, response: GoalResponse) {
        let request_id = response.request_id;
        if !active.is_connected() {
            self.stats.clients_gone += 1;
            debug!(request_id, "client gone before its answer");
            return;
        }
        let sent = active
            .loan_uninit()
            .map_err(|e| format!("{e:?}"))
            .and_then(|l| l.write_payload(response).send().map_err(|e| format!("{e:?}")));
        if let Err(e) = sent {
            self.stats.clients_gone += 1;
            debug!(request_id, "client gone before its answer: {e}");
            return;
        }
        if let Some(n) = self.stats.sent.get_mut(response.status as usize) {
            *n += 1;
        }
        drop(active);
        if listener == 0 {
            let _ = ports.wake_clients.notify();
        } else {
            ports.wake_clients.for_each_listener(|m, details| {
                if details.listener_id.value() == listener {
                    let _ = m.notify();
                    CallbackProgression::Stop
                } else {
                    CallbackProgression::Continue
                }
            });
        }
    }
}
