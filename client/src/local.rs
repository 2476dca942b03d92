//! The iceoryx2 link: connect to a daemon on this host, loan, send, block
//! with a timeout.
//!
//! A request is loaned from shared memory, the cloud is written into it in
//! place, the daemon is woken through its event service, and the client
//! sleeps on its own listener until the daemon wakes it; only a client whose
//! recent answers came back within microseconds spins briefly first
//! ([`spin_window`]). The answer is read where it lies in shared memory.

use std::time::{Duration, Instant};

use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client as IoxClient;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::request_mut::RequestMut;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::client::ClientCreateError;
use lhgd_shared::limits;
use lhgd_shared::wire::{GoalResponse, Point, RequestHeader, ServiceNames};

use crate::transport::{ClientConfig, ClientError, transport};

type Svc = ipc::Service;
pub(crate) type Pending = PendingResponse<Svc, [Point], RequestHeader, GoalResponse, ()>;
type Response = iceoryx2::response::Response<Svc, GoalResponse, ()>;
pub(crate) type Request = RequestMut<Svc, [Point], RequestHeader, GoalResponse, ()>;
pub(crate) type UninitRequest = iceoryx2::request_mut_uninit::RequestMutUninit<
    Svc,
    [core::mem::MaybeUninit<Point>],
    RequestHeader,
    GoalResponse,
    (),
>;

/// A connection to a daemon on this host.
pub(crate) struct LocalLink {
    service: String,
    timeout: Duration,
    // Field order is drop order: ports before the node.
    port: IoxClient<Svc, [Point], RequestHeader, GoalResponse, ()>,
    wake_daemon: Notifier<Svc>,
    listener: Listener<Svc>,
    pub(crate) listener_id: u128,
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

impl LocalLink {
    /// Opens the daemon's services; fails with [`ClientError::DaemonNotRunning`]
    /// when no daemon serves `config.service`.
    pub(crate) fn connect(config: &ClientConfig) -> Result<LocalLink, ClientError> {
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
        Ok(LocalLink {
            service,
            timeout: config.timeout,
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

    pub(crate) fn loan(&self, n: usize) -> Result<UninitRequest, ClientError> {
        self.port
            .loan_slice_uninit(n)
            .map_err(transport("loaning a request buffer"))
    }

    pub(crate) fn send(&self, mut request: Request, header: RequestHeader) -> Result<Pending, ClientError> {
        *request.user_header_mut() = header;
        let pending = request.send().map_err(transport("sending"))?;
        if pending.number_of_server_connections() == 0 {
            return Err(ClientError::DaemonGone {
                service: self.service.clone(),
            });
        }
        self.wake_daemon
            .notify()
            .map_err(transport("waking the daemon"))?;
        Ok(pending)
    }

    /// Polls briefly when this client's answers come back within
    /// microseconds ([`spin_window`]), then sleeps on the listener until the
    /// answer arrives, the daemon goes away or the timeout passes.
    ///
    /// `read` takes the answer where it lies in shared memory: a planning
    /// client reads only the candidates sent, instead of copying the whole
    /// 4 KiB response (a third of the client's time in a round trip).
    pub(crate) fn wait<T>(
        &self,
        pending: &Pending,
        request_id: u64,
        start: Instant,
        read: impl FnOnce(&GoalResponse) -> T,
    ) -> Result<T, ClientError> {
        let r = self.receive(pending, request_id, start)?;
        Ok(read(r.payload()))
    }

    /// The answer to `request_id`, still in shared memory.
    fn receive(&self, pending: &Pending, request_id: u64, start: Instant) -> Result<Response, ClientError> {
        // How often a sleeping client checks that the daemon still lives.
        const LIVENESS: Duration = Duration::from_millis(100);
        let ours = |pending: &Pending| -> Result<Option<Response>, ClientError> {
            while let Some(r) = pending.receive().map_err(transport("receiving"))? {
                // An answer meant for a dead client whose connection slot this
                // client inherited can arrive here; the id tells them apart.
                if r.payload().request_id == request_id {
                    return Ok(Some(r));
                }
            }
            Ok(None)
        };
        let answered = |r: Response| {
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
                    service: self.service.clone(),
                });
            }
            let left = self.timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Err(ClientError::Timeout {
                    request_id,
                    after: self.timeout,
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
