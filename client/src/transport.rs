//! The connection to a daemon, over either transport: iceoryx2 shared
//! memory to a daemon on this host ([`crate::local`], the default), or Zenoh
//! to a daemon on another host through its `lhgd-gateway` (the `zenoh`
//! feature). [`Client::plan`] and its errors are the same over both.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use lhgd_shared::wire::{GoalResponse, Point, RequestHeader};
use lhgd_shared::{DEFAULT_SERVICE, Status, WIRE_VERSION, limits};

use crate::local::{self, LocalLink};
use crate::query::{GoalAnswer, GoalQuery, RequestError};
#[cfg(feature = "zenoh")]
use crate::remote::{self, ZenohLink};

/// Which transport carries the requests.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum Transport {
    /// iceoryx2 shared memory to the daemon on this host serving `service`.
    #[default]
    Local,
    /// Zenoh to an `lhgd-gateway` (and the daemon behind it) on another host.
    #[cfg(feature = "zenoh")]
    Zenoh(ZenohEndpoint),
}

/// Where an `lhgd-gateway` listens, for [`Transport::Zenoh`].
#[cfg(feature = "zenoh")]
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ZenohEndpoint {
    /// The gateway's key expression, e.g. `lhgd/planner-1/goal_pose`.
    pub key: String,
    /// Zenoh locators of the gateway, e.g. `tcp/10.0.0.5:7447`.
    pub connect: Vec<String>,
    /// A Zenoh JSON5 config file for what these fields do not set (TLS,
    /// access control, timeouts); `mode`, `connect/endpoints` and
    /// multicast scouting are always set from here on top of it.
    pub config_file: Option<std::path::PathBuf>,
}

#[cfg(feature = "zenoh")]
impl ZenohEndpoint {
    /// A gateway serving `key` at one locator, no config file.
    pub fn new(key: &str, locator: &str) -> ZenohEndpoint {
        ZenohEndpoint {
            key: key.into(),
            connect: vec![locator.into()],
            config_file: None,
        }
    }

    /// `key at locator, …` for error messages.
    pub fn describe(&self) -> String {
        format!("`{}` at {}", self.key, self.connect.join(", "))
    }
}

/// How to reach the daemon.
#[derive(Debug, Clone)]
pub struct ClientConfig {
    /// The daemon's `service` setting (the local transport's service name).
    pub service: String,
    /// Longest wait for one answer; also sent as the request's deadline.
    pub timeout: Duration,
    /// Largest cloud this client will send (sizes its shared-memory segment).
    pub max_points: usize,
    /// iceoryx2 on this host (default) or Zenoh through a gateway.
    pub transport: Transport,
}

impl Default for ClientConfig {
    fn default() -> Self {
        ClientConfig {
            service: DEFAULT_SERVICE.into(),
            timeout: Duration::from_secs(2),
            max_points: limits::MAX_POINTS,
            transport: Transport::Local,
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
    /// Zenoh transport: no Zenoh session could be opened to the endpoints.
    #[error(
        "cannot reach an lhgd-gateway at {endpoint}: {detail}; start `lhgd-gateway` there or check the locator"
    )]
    GatewayUnreachable { endpoint: String, detail: String },
    /// Zenoh transport: the endpoints answer, but no gateway serves the key.
    #[error(
        "no lhgd-gateway serves `{key}` ({endpoint} answers, but not on that key): check the key expression"
    )]
    NoGateway { key: String, endpoint: String },
    /// Zenoh transport: a request ended without an answer because no gateway
    /// serves the key any more.
    #[error("the lhgd-gateway serving `{key}` went away; restart it, then call `reconnect`")]
    GatewayGone { key: String },
    #[error("request not sent: {0}")]
    Invalid(#[from] RequestError),
    /// A transport failure no other variant describes; `source` is
    /// iceoryx2's or Zenoh's own error.
    #[error("transport: {what}: {source}")]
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
            ClientError::DaemonNotRunning { .. }
            | ClientError::GatewayUnreachable { .. }
            | ClientError::GatewayGone { .. }
            | ClientError::NoGateway { .. } => true,
            ClientError::Rejected { status, .. } => status.is_transient(),
            _ => false,
        }
    }
}

pub(crate) fn transport<E: std::error::Error + Send + Sync + 'static>(
    what: &'static str,
) -> impl Fn(E) -> ClientError {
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

enum Link {
    // Boxed: the iceoryx2 ports are ~3 KB, the Zenoh session a pointer.
    Local(Box<LocalLink>),
    #[cfg(feature = "zenoh")]
    Zenoh(ZenohLink),
}

/// A connection to the daemon. Not `Send`: create one per thread.
pub struct Client {
    config: ClientConfig,
    link: Link,
}

/// A request buffer for the caller to fill in place: loaned from shared
/// memory on the local transport, on the heap over Zenoh. Write the cloud
/// with [`Loan::points_mut`], then hand it to [`Client::send_loan`].
pub struct Loan {
    buffer: LoanBuffer,
}

enum LoanBuffer {
    Shared(local::Request),
    #[cfg(feature = "zenoh")]
    Heap(Vec<Point>),
}

enum PendingAnswer {
    Local(local::Pending),
    #[cfg(feature = "zenoh")]
    Zenoh(remote::Pending),
}

/// A sent request whose answer has not been collected. Dropping it abandons
/// the request (the daemon skips or discards it).
pub struct InFlight {
    pending: PendingAnswer,
    request_id: u64,
    start: Instant,
}

impl InFlight {
    pub fn request_id(&self) -> u64 {
        self.request_id
    }

    /// Blocks (sleeping) until the answer arrives or the client's timeout passes.
    pub fn wait(self, client: &Client) -> Result<GoalAnswer, ClientError> {
        client.wait_response(&self, |response| self.answer(client, response))?
    }

    /// The answer, or the error, that `response` carries.
    fn answer(&self, client: &Client, response: &GoalResponse) -> Result<GoalAnswer, ClientError> {
        let round_trip_us = self.start.elapsed().as_micros() as u64;
        if response.version != WIRE_VERSION {
            return Err(ClientError::VersionMismatch {
                daemon: response.version,
                client: WIRE_VERSION,
            });
        }
        let request_id = self.request_id;
        match response.status() {
            Some(Status::Ok) => Ok(GoalAnswer::from_wire(response, round_trip_us)),
            Some(Status::Busy) => Err(ClientError::Busy {
                message: response.message().to_string(),
            }),
            // The gateway reaches no daemon: the same error as a local
            // client whose daemon went away.
            Some(Status::DaemonUnavailable) => Err(ClientError::DaemonGone {
                service: format!("{} ({})", client.target(), response.message()),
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
    /// The cloud, in the buffer the request is sent from (zeroed on loan).
    pub fn points_mut(&mut self) -> &mut [Point] {
        match &mut self.buffer {
            LoanBuffer::Shared(r) => r.payload_mut(),
            #[cfg(feature = "zenoh")]
            LoanBuffer::Heap(v) => v,
        }
    }

    pub fn points(&self) -> &[Point] {
        match &self.buffer {
            LoanBuffer::Shared(r) => r.payload(),
            #[cfg(feature = "zenoh")]
            LoanBuffer::Heap(v) => v,
        }
    }
}

fn now_unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

impl Client {
    /// Opens the connection `config.transport` names. Locally it fails with
    /// [`ClientError::DaemonNotRunning`] when no daemon serves
    /// `config.service`; over Zenoh with [`ClientError::GatewayUnreachable`]
    /// or [`ClientError::NoGateway`].
    pub fn connect(config: &ClientConfig) -> Result<Client, ClientError> {
        let link = match &config.transport {
            Transport::Local => Link::Local(Box::new(LocalLink::connect(config)?)),
            #[cfg(feature = "zenoh")]
            Transport::Zenoh(endpoint) => Link::Zenoh(ZenohLink::connect(config, endpoint)?),
        };
        Ok(Client {
            config: config.clone(),
            link,
        })
    }

    /// Drops this connection and opens a new one (after a daemon or
    /// gateway restart).
    pub fn reconnect(&mut self) -> Result<(), ClientError> {
        *self = Client::connect(&self.config)?;
        Ok(())
    }

    pub fn config(&self) -> &ClientConfig {
        &self.config
    }

    /// The service or gateway key this client talks to, for messages.
    fn target(&self) -> String {
        match &self.config.transport {
            Transport::Local => self.config.service.clone(),
            #[cfg(feature = "zenoh")]
            Transport::Zenoh(e) => e.key.clone(),
        }
    }

    /// Plans one query: validates it, copies its cloud straight into a loaned
    /// shared-memory buffer (or a Zenoh query), waits for the answer up to
    /// `config.timeout`.
    pub fn plan(&self, query: &GoalQuery) -> Result<GoalAnswer, ClientError> {
        self.submit(query)?.wait(self)
    }

    /// Sends one query and returns at once; [`InFlight::wait`] collects the
    /// answer (the controller can work meanwhile).
    pub fn submit(&self, query: &GoalQuery) -> Result<InFlight, ClientError> {
        let header = self.checked_header(query, &query.cloud)?;
        match &self.link {
            Link::Local(link) => {
                let request = link.loan(query.cloud.len())?.write_from_slice(&query.cloud);
                self.send_local(link, request, header)
            }
            #[cfg(feature = "zenoh")]
            Link::Zenoh(link) => Self::send_zenoh(link, &header, &query.cloud),
        }
    }

    /// A request buffer of `n_points` for the caller to fill in place.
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
        let buffer = match &self.link {
            Link::Local(link) => LoanBuffer::Shared(link.loan(n_points)?.write_from_fn(|_| [0.0; 3])),
            #[cfg(feature = "zenoh")]
            Link::Zenoh(_) => LoanBuffer::Heap(vec![[0.0; 3]; n_points]),
        };
        Ok(Loan { buffer })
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
        let inflight = match (&self.link, loan.buffer) {
            (Link::Local(link), LoanBuffer::Shared(request)) => self.send_local(link, request, header)?,
            #[cfg(feature = "zenoh")]
            (Link::Zenoh(link), LoanBuffer::Heap(cloud)) => Self::send_zenoh(link, &header, &cloud)?,
            #[cfg(feature = "zenoh")]
            _ => {
                return Err(RequestError {
                    status: Status::BadParameter,
                    message: "send_loan: the loan came from a connection of another transport".into(),
                }
                .into());
            }
        };
        inflight.wait(self)
    }

    /// Sends a wire header and cloud exactly as given, with no client-side
    /// checks, and returns the daemon's raw response. For conformance and
    /// fault tests that must reach the daemon with what a foreign client
    /// could send, and for the gateway; controllers use [`Client::plan`].
    /// Locally a zero `listener_id` is replaced by this client's; any other
    /// is sent as given. Over Zenoh the gateway sets its own.
    pub fn send_header(
        &self,
        mut header: RequestHeader,
        cloud: &[Point],
    ) -> Result<GoalResponse, ClientError> {
        let inflight = match &self.link {
            Link::Local(link) => {
                if header.listener() == 0 {
                    header.set_listener(link.listener_id);
                }
                let request = link.loan(cloud.len())?.write_from_slice(cloud);
                self.send_local(link, request, header)?
            }
            #[cfg(feature = "zenoh")]
            Link::Zenoh(link) => Self::send_zenoh(link, &header, cloud)?,
        };
        self.wait_response(&inflight, |r| *r)
    }

    fn checked_header(&self, query: &GoalQuery, cloud: &[Point]) -> Result<RequestHeader, ClientError> {
        let id = next_request_id();
        let mut header = query.header(id)?;
        header
            .decode(cloud, self.config.max_points)
            .map_err(RequestError::from)?;
        match &self.link {
            Link::Local(link) => header.set_listener(link.listener_id),
            // Over Zenoh the listener is the gateway's business (0 here).
            #[cfg(feature = "zenoh")]
            Link::Zenoh(_) => {}
        }
        header.deadline_unix_ns = now_unix_ns().saturating_add(self.config.timeout.as_nanos() as u64);
        Ok(header)
    }

    fn send_local(
        &self,
        link: &LocalLink,
        request: local::Request,
        header: RequestHeader,
    ) -> Result<InFlight, ClientError> {
        let start = Instant::now();
        let pending = link.send(request, header)?;
        Ok(InFlight {
            pending: PendingAnswer::Local(pending),
            request_id: header.request_id,
            start,
        })
    }

    #[cfg(feature = "zenoh")]
    fn send_zenoh(
        link: &ZenohLink,
        header: &RequestHeader,
        cloud: &[Point],
    ) -> Result<InFlight, ClientError> {
        let start = Instant::now();
        let pending = link.send(header, cloud)?;
        Ok(InFlight {
            pending: PendingAnswer::Zenoh(pending),
            request_id: header.request_id,
            start,
        })
    }

    /// Waits for `inflight`'s answer and hands it to `read` where it lies.
    fn wait_response<T>(
        &self,
        inflight: &InFlight,
        read: impl FnOnce(&GoalResponse) -> T,
    ) -> Result<T, ClientError> {
        match (&self.link, &inflight.pending) {
            (Link::Local(link), PendingAnswer::Local(p)) => {
                link.wait(p, inflight.request_id, inflight.start, read)
            }
            #[cfg(feature = "zenoh")]
            (Link::Zenoh(link), PendingAnswer::Zenoh(p)) => {
                link.wait(p, inflight.request_id, inflight.start, read)
            }
            #[cfg(feature = "zenoh")]
            _ => Err(RequestError {
                status: Status::BadParameter,
                message: "this request was sent on a connection of another transport".into(),
            }
            .into()),
        }
    }
}
