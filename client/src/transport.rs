//! The iceoryx2 side of the client: connect, send, block with a timeout.
//!
//! A request is loaned from shared memory, the cloud is written into it in
//! place, the daemon is woken through its event service, and the client
//! sleeps on its own listener until the daemon wakes it (no busy polling).

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client as IoxClient;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::request_mut::RequestMut;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::client::ClientCreateError;
use lhgd_shared::wire::{GoalResponse, Point, RequestHeader, ServiceNames};
use lhgd_shared::{DEFAULT_SERVICE, Status, WIRE_VERSION, limits};

use crate::query::{GoalAnswer, GoalQuery, RequestError};

type Svc = ipc::Service;
type Pending = PendingResponse<Svc, [Point], RequestHeader, GoalResponse, ()>;
type Request = RequestMut<Svc, [Point], RequestHeader, GoalResponse, ()>;
type UninitRequest = iceoryx2::request_mut_uninit::RequestMutUninit<
    Svc,
    [core::mem::MaybeUninit<Point>],
    RequestHeader,
    GoalResponse,
    (),
>;

/// How to reach the daemon.
#[derive(Debug, Clone)]
pub struct ClientConfig {
    /// The daemon's `service` setting.
    pub service: String,
    /// Longest wait for one answer; also sent as the request's deadline.
    pub timeout: Duration,
    /// Largest cloud this client will send (sizes its shared-memory segment).
    pub max_points: usize,
}

impl Default for ClientConfig {
    fn default() -> Self {
        ClientConfig {
            service: DEFAULT_SERVICE.into(),
            timeout: Duration::from_secs(2),
            max_points: limits::MAX_POINTS,
        }
    }
}

/// Why a request got no goal poses.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error(
        "no lhgd-daemon serves `{service}`: start it with `lhgd-daemon --config configs/rack.toml` (or check the service name)"
    )]
    DaemonNotRunning { service: String },
    #[error(
        "the daemon serving `{service}` accepts no more clients ({detail}); raise `iceoryx2.max_clients` in its config"
    )]
    TooManyClients { service: String, detail: String },
    #[error(
        "the daemon serving `{service}` speaks another wire layout ({detail}); rebuild this client against it"
    )]
    Incompatible { service: String, detail: String },
    #[error("no answer to request {request_id} within {after:?}")]
    Timeout { request_id: u64, after: Duration },
    #[error("daemon busy: {message}; retry later")]
    Busy { message: String },
    #[error("daemon rejected request {request_id}: {status:?}: {message}")]
    Rejected {
        request_id: u64,
        status: Status,
        message: String,
    },
    #[error("wire version mismatch: daemon {daemon}, client {client}; rebuild the client")]
    VersionMismatch { daemon: u16, client: u16 },
    #[error("the daemon serving `{service}` went away; restart it, then call `reconnect`")]
    DaemonGone { service: String },
    #[error("request not sent: {0}")]
    Invalid(#[from] RequestError),
    /// An iceoryx2 failure no other variant describes; `source` is
    /// iceoryx2's own error.
    #[error("iceoryx2: {what}: {source}")]
    Transport {
        what: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl ClientError {
    /// Whether retrying later (or after `reconnect`) can succeed.
    pub fn is_transient(&self) -> bool {
        match self {
            ClientError::Timeout { .. } | ClientError::Busy { .. } | ClientError::DaemonGone { .. } => true,
            ClientError::DaemonNotRunning { .. } => true,
            ClientError::Rejected { status, .. } => status.is_transient(),
            _ => false,
        }
    }
}

fn transport<E: std::error::Error + Send + Sync + 'static>(what: &'static str) -> impl Fn(E) -> ClientError {
    move |e| ClientError::Transport {
        what,
        source: Box::new(e),
    }
}

/// Request ids: the process id in the high half, a counter in the low half,
/// so ids differ across every live client process.
static NEXT_ID: AtomicU64 = AtomicU64::new(0);

fn next_request_id() -> u64 {
    ((std::process::id() as u64) << 32) | (NEXT_ID.fetch_add(1, Ordering::Relaxed) & 0xffff_ffff)
}

/// A connection to the daemon. Not `Send`: create one per thread.
pub struct Client {
    config: ClientConfig,
    // Field order is drop order: ports before the node.
    port: IoxClient<Svc, [Point], RequestHeader, GoalResponse, ()>,
    wake_daemon: Notifier<Svc>,
    listener: Listener<Svc>,
    listener_id: u128,
    last_liveness_check: std::cell::Cell<Instant>,
    /// Smoothed round trip of this client's recent answers (µs); decides
    /// whether waiting starts with a short spin (see [`spin_window`]).
    recent_rtt_us: std::cell::Cell<f64>,
    node: Node<Svc>,
}

/// Round trips at or below this are answered faster than a sleep/wake-up
/// costs, so the client polls for them instead of sleeping.
const SPIN_IF_RTT_BELOW: Duration = Duration::from_micros(200);

/// How long to poll before sleeping: twice the smoothed round trip when
/// recent answers came back within [`SPIN_IF_RTT_BELOW`], else nothing — a
/// client whose requests take milliseconds (the daemon computing) never spins
/// and leaves the CPU to the daemon.
fn spin_window(recent_rtt_us: f64) -> Duration {
    // Not finite (no answer yet) or slow: sleep at once.
    if !(recent_rtt_us.is_finite() && recent_rtt_us <= SPIN_IF_RTT_BELOW.as_secs_f64() * 1e6) {
        return Duration::ZERO;
    }
    (Duration::from_secs_f64(recent_rtt_us.max(0.0) / 1e6) * 2).min(SPIN_IF_RTT_BELOW)
}

/// A request buffer loaned from shared memory; write the cloud with
/// [`Loan::points_mut`], then hand it to [`Client::send_loan`].
pub struct Loan {
    request: Request,
}

/// A sent request whose answer has not been collected. Dropping it abandons
/// the request (the daemon skips or discards it).
pub struct InFlight {
    pending: Pending,
    request_id: u64,
    start: Instant,
}

impl InFlight {
    pub fn request_id(&self) -> u64 {
        self.request_id
    }

    /// Blocks (sleeping) until the answer arrives or the client's timeout passes.
    pub fn wait(self, client: &Client) -> Result<GoalAnswer, ClientError> {
        let response = client.wait_response(&self)?;
        let round_trip_us = self.start.elapsed().as_micros() as u64;
        if response.version != WIRE_VERSION {
            return Err(ClientError::VersionMismatch {
                daemon: response.version,
                client: WIRE_VERSION,
            });
        }
        let request_id = self.request_id;
        match response.status() {
            Some(Status::Ok) => Ok(GoalAnswer::from_wire(&response, round_trip_us)),
            Some(Status::Busy) => Err(ClientError::Busy {
                message: response.message().to_string(),
            }),
            Some(status) => Err(ClientError::Rejected {
                request_id,
                status,
                message: response.message().to_string(),
            }),
            None => Err(ClientError::Rejected {
                request_id,
                status: Status::Internal,
                message: format!("unknown status code {} from the daemon", response.status),
            }),
        }
    }
}

impl Loan {
    /// The cloud, in the shared-memory segment the daemon reads (zeroed on loan).
    pub fn points_mut(&mut self) -> &mut [Point] {
        self.request.payload_mut()
    }

    pub fn points(&self) -> &[Point] {
        self.request.payload()
    }
}

fn now_unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl Client {
    /// Opens the daemon's services; fails with [`ClientError::DaemonNotRunning`]
    /// when no daemon serves `config.service`.
    pub fn connect(config: &ClientConfig) -> Result<Client, ClientError> {
        // iceoryx2's own notices (e.g. "no config file") are noise to a
        // controller; IOX2_LOG_LEVEL still overrides.
        set_log_level_from_env_or(LogLevel::Error);
        let names = ServiceNames::new(&config.service);
        let name = |s: &str| ServiceName::new(s).map_err(transport("service name"));
        let node = NodeBuilder::new()
            .name(&NodeName::new("lhgd-client").map_err(transport("node name"))?)
            // The controller owns its signals; the client must not swallow SIGINT.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(transport("creating the node"))?;
        let service = config.service.clone();
        let requests = node
            .service_builder(&name(&names.requests)?)
            .request_response::<[Point], GoalResponse>()
            .request_user_header::<RequestHeader>()
            .open()
            .map_err(|e| match e {
                RequestResponseOpenError::DoesNotExist => ClientError::DaemonNotRunning {
                    service: service.clone(),
                },
                RequestResponseOpenError::ExceedsMaxNumberOfNodes => ClientError::TooManyClients {
                    service: service.clone(),
                    detail: "node limit reached".into(),
                },
                RequestResponseOpenError::IncompatibleRequestOrResponseType
                | RequestResponseOpenError::IncompatibleMessagingPattern => ClientError::Incompatible {
                    service: service.clone(),
                    detail: format!("{e:?}"),
                },
                other => transport("opening the request service")(other),
            })?;
        let port = requests
            .client_builder()
            .initial_max_slice_len(config.max_points.clamp(1, limits::MAX_POINTS))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| match e {
                ClientCreateError::ExceedsMaxSupportedClients => ClientError::TooManyClients {
                    service: service.clone(),
                    detail: "client limit reached".into(),
                },
                other => transport("creating the client port")(other),
            })?;
        let wake_daemon = node
            .service_builder(&name(&names.wake_daemon)?)
            .event()
            .open()
            .map_err(|_| ClientError::DaemonNotRunning {
                service: service.clone(),
            })?
            .notifier_builder()
            .create()
            .map_err(|e| ClientError::TooManyClients {
                service: service.clone(),
                detail: format!("wake-up notifier: {e:?}"),
            })?;
        let listener = node
            .service_builder(&name(&names.wake_clients)?)
            .event()
            .open()
            .map_err(|_| ClientError::DaemonNotRunning {
                service: service.clone(),
            })?
            .listener_builder()
            .create()
            .map_err(|e| ClientError::TooManyClients {
                service: service.clone(),
                detail: format!("answer listener: {e:?}"),
            })?;
        let listener_id = listener.id().value();
        Ok(Client {
            config: config.clone(),
            port,
            wake_daemon,
            listener,
            listener_id,
            last_liveness_check: std::cell::Cell::new(Instant::now()),
            // Unknown until the first answer: start by sleeping.
            recent_rtt_us: std::cell::Cell::new(f64::INFINITY),
            node,
        })
    }

    /// Drops this connection and opens a new one (after a daemon restart).
    pub fn reconnect(&mut self) -> Result<(), ClientError> {
        *self = Client::connect(&self.config)?;
        Ok(())
    }

    pub fn config(&self) -> &ClientConfig {
        &self.config
    }

    /// Plans one query: validates it, copies its cloud straight into a loaned
    /// shared-memory buffer, waits for the answer up to `config.timeout`.
    pub fn plan(&self, query: &GoalQuery) -> Result<GoalAnswer, ClientError> {
        self.submit(query)?.wait(self)
    }

    /// Sends one query and returns at once; [`InFlight::wait`] collects the
    /// answer (the controller can work meanwhile).
    pub fn submit(&self, query: &GoalQuery) -> Result<InFlight, ClientError> {
        let header = self.checked_header(query, &query.cloud)?;
        let request = self.loan_raw(query.cloud.len())?.write_from_slice(&query.cloud);
        self.send(request, header)
    }

    /// Loans a request buffer of `n_points` for the caller to fill in place.
    pub fn loan(&self, n_points: usize) -> Result<Loan, ClientError> {
        let max = self.config.max_points.min(limits::MAX_POINTS);
        if n_points > max {
            return Err(RequestError {
                status: Status::TooLarge,
                message: format!(
                    "{n_points} points, this client sends at most {max} (ClientConfig::max_points)"
                ),
            }
            .into());
        }
        let request = self.loan_raw(n_points)?;
        Ok(Loan {
            request: request.write_from_fn(|_| [0.0; 3]),
        })
    }

    /// Sends a loaned request with `query`'s other fields and waits for the
    /// answer; `query.cloud` must be empty (the cloud is the loan's).
    pub fn send_loan(&self, loan: Loan, query: &GoalQuery) -> Result<GoalAnswer, ClientError> {
        if !query.cloud.is_empty() {
            return Err(RequestError {
                status: Status::BadParameter,
                message: "send_loan: the cloud is in the loan; leave query.cloud empty".into(),
            }
            .into());
        }
        let header = self.checked_header(query, loan.points())?;
        self.send(loan.request, header)?.wait(self)
    }

    /// Sends a wire header and cloud exactly as given, with no client-side
    /// checks, and returns the daemon's raw response. For conformance and
    /// fault tests that must reach the daemon with what a foreign client
    /// could send; controllers use [`Client::plan`]. A zero `listener_id`
    /// is replaced by this client's; any other is sent as given.
    pub fn send_header(
        &self,
        mut header: RequestHeader,
        cloud: &[Point],
    ) -> Result<GoalResponse, ClientError> {
        if header.listener() == 0 {
            header.set_listener(self.listener_id);
        }
        let request = self.loan_raw(cloud.len())?.write_from_slice(cloud);
        let inflight = self.send(request, header)?;
        self.wait_response(&inflight)
    }

    fn checked_header(&self, query: &GoalQuery, cloud: &[Point]) -> Result<RequestHeader, ClientError> {
        let id = next_request_id();
        let mut header = query.header(id)?;
        header
            .decode(cloud, self.config.max_points)
            .map_err(RequestError::from)?;
        header.set_listener(self.listener_id);
        header.deadline_unix_ns = now_unix_ns().saturating_add(self.config.timeout.as_nanos() as u64);
        Ok(header)
    }

    fn loan_raw(&self, n: usize) -> Result<UninitRequest, ClientError> {
        self.port
            .loan_slice_uninit(n)
            .map_err(transport("loaning a request buffer"))
    }

    fn send(&self, mut request: Request, header: RequestHeader) -> Result<InFlight, ClientError> {
        *request.user_header_mut() = header;
        let start = Instant::now();
        let pending = request.send().map_err(transport("sending"))?;
        if pending.number_of_server_connections() == 0 {
            return Err(ClientError::DaemonGone {
                service: self.config.service.clone(),
            });
        }
        self.wake_daemon
            .notify()
            .map_err(transport("waking the daemon"))?;
        Ok(InFlight {
            pending,
            request_id: header.request_id,
            start,
        })
    }

    fn wait_response(&self, inflight: &InFlight) -> Result<GoalResponse, ClientError> {
        self.wait(&inflight.pending, inflight.request_id, inflight.start)
    }

    /// Polls briefly when this client's answers come back within
    /// microseconds ([`spin_window`]), then sleeps on the listener until the
    /// answer arrives, the daemon goes away or the timeout passes.
    fn wait(&self, pending: &Pending, request_id: u64, start: Instant) -> Result<GoalResponse, ClientError> {
        // How often a sleeping client checks that the daemon still lives.
        const LIVENESS: Duration = Duration::from_millis(100);
        let ours = |pending: &Pending| -> Result<Option<GoalResponse>, ClientError> {
            while let Some(r) = pending.receive().map_err(transport("receiving"))? {
                // An answer meant for a dead client whose connection slot this
                // client inherited can arrive here; the id tells them apart.
                if r.payload().request_id == request_id {
                    return Ok(Some(*r.payload()));
                }
            }
            Ok(None)
        };
        let answered = |r: GoalResponse| {
            let rtt = start.elapsed().as_secs_f64() * 1e6;
            let old = self.recent_rtt_us.get();
            self.recent_rtt_us.set(if old.is_finite() {
                0.75 * old + 0.25 * rtt
            } else {
                rtt
            });
            Ok(r)
        };
        let spin_until = start + spin_window(self.recent_rtt_us.get());
        while Instant::now() < spin_until {
            if let Some(r) = ours(pending)? {
                return answered(r);
            }
            std::hint::spin_loop();
        }
        loop {
            if let Some(r) = ours(pending)? {
                return answered(r);
            }
            if !pending.is_connected() {
                // The daemon drops its side right after answering: the answer
                // may have landed between the receive above and this check.
                if let Some(r) = ours(pending)? {
                    return answered(r);
                }
                return Err(ClientError::DaemonGone {
                    service: self.config.service.clone(),
                });
            }
            let left = self.config.timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Err(ClientError::Timeout {
                    request_id,
                    after: self.config.timeout,
                });
            }
            // Another request's late answer can wake us too: loop and check.
            self.listener
                .timed_wait(|_| {}, left.min(LIVENESS))
                .map_err(transport("waiting"))?;
            if start.elapsed() > LIVENESS && self.last_liveness_check.get().elapsed() >= LIVENESS {
                // A SIGKILLed daemon leaves its server port registered. Living
                // processes reclaim dead ones in iceoryx2; doing it here drops
                // the dead server, which `is_connected` then reports. A node
                // counts as dead only when its process is gone (lock-based
                // monitoring), so a busy but live daemon is never given up.
                self.last_liveness_check.set(Instant::now());
                let _ = self.node.try_cleanup_dead_nodes();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_fast_answers_make_the_client_spin() {
        assert_eq!(spin_window(f64::INFINITY), Duration::ZERO, "no answer yet: sleep");
        assert_eq!(spin_window(30_000.0), Duration::ZERO, "a planning request: sleep");
        assert_eq!(spin_window(201.0), Duration::ZERO);
        assert_eq!(spin_window(20.0), Duration::from_micros(40));
        assert_eq!(spin_window(150.0), SPIN_IF_RTT_BELOW, "capped");
    }
}
