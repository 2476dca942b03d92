//! The Zenoh side: session, queryable, bounded queue, workers, liveliness
//! token, and the loop that waits for SIGINT/SIGTERM.
//!
//! Each query's payload is a request frame; a worker forwards it
//! ([`crate::forward::Forwarder`]) and replies with the response frame on
//! the query's key. [`crate::dispatch`] picks the worker; when every worker
//! is busy and the backlog is full, the query is answered `Busy` at once
//! rather than left to time out.

use std::time::Duration;

use iceoryx2::prelude::*;
use lhgd_shared::wire::GoalResponse;
use lhgd_shared::{Status, frame};
use tracing::{debug, info, warn};
use zenoh::Wait;
use zenoh::query::Query;

use crate::Settings;
use crate::dispatch::{Inbox, Outbox, dispatch};
use crate::forward::Forwarder;

/// Why the gateway could not start.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    #[error("`{key}` is not a Zenoh key expression: {detail}")]
    BadKey { key: String, detail: String },
    #[error("Zenoh config: {0}")]
    Config(String),
    #[error("cannot open the Zenoh session listening on {listen}: {detail} (is the port in use?)")]
    Open { listen: String, detail: String },
    #[error("Zenoh: {what}: {detail}")]
    Zenoh { what: &'static str, detail: String },
    #[error("iceoryx2 (signal handling): {0}")]
    Signals(String),
}

/// The Zenoh config of the gateway's session: peer mode, listening on
/// `settings.listen` only, connecting to `settings.connect` only (none by
/// default), multicast scouting off.
pub fn session_config(settings: &Settings) -> Result<zenoh::Config, GatewayError> {
    let mut config = match &settings.zenoh_config {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| GatewayError::Config(format!("reading {}: {e}", path.display())))?,
        None => zenoh::Config::default(),
    };
    let list = |items: &[String]| {
        let quoted: Vec<String> = items.iter().map(|s| format!("{s:?}")).collect();
        format!("[{}]", quoted.join(", "))
    };
    for (key, value) in [
        ("mode", "\"peer\"".to_string()),
        ("listen/endpoints", list(&settings.listen)),
        ("connect/endpoints", list(&settings.connect)),
        ("scouting/multicast/enabled", "false".to_string()),
    ] {
        config
            .insert_json5(key, &value)
            .map_err(|e| GatewayError::Config(format!("`{key}` = {value}: {e}")))?;
    }
    Ok(config)
}

/// Runs the gateway until SIGINT or SIGTERM; logs `ready` once it serves.
pub fn run(settings: &Settings) -> Result<(), GatewayError> {
    zenoh::key_expr::KeyExpr::try_from(settings.key.as_str()).map_err(|e| GatewayError::BadKey {
        key: settings.key.clone(),
        detail: e.to_string(),
    })?;
    // iceoryx2's signal handling: `node.wait` returns on SIGINT/SIGTERM.
    set_log_level_from_env_or(LogLevel::Error);
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<ipc::Service>()
        .map_err(|e| GatewayError::Signals(format!("{e:?}")))?;

    let session = zenoh::open(session_config(settings)?)
        .wait()
        .map_err(|e| GatewayError::Open {
            listen: settings.listen.join(", "),
            detail: e.to_string(),
        })?;
    let (queue, inboxes) = dispatch::<Query>(settings.workers, settings.queue);
    let workers: Vec<_> = inboxes
        .into_iter()
        .map(|inbox| {
            let service = settings.service.clone();
            let timeout = settings.timeout;
            std::thread::Builder::new()
                .name(format!("gateway-worker-{}", inbox.id()))
                .spawn(move || work(&inbox, &service, timeout))
                .expect("spawning a worker thread")
        })
        .collect();
    let queryable = session
        .declare_queryable(settings.key.as_str())
        .callback(move |query| enqueue(&queue, query))
        .wait()
        .map_err(|e| GatewayError::Zenoh {
            what: "declaring the queryable",
            detail: e.to_string(),
        })?;
    // Clients check this token on connect: "is a gateway on this key?"
    let token = session
        .liveliness()
        .declare_token(settings.key.as_str())
        .wait()
        .map_err(|e| GatewayError::Zenoh {
            what: "declaring the liveliness token",
            detail: e.to_string(),
        })?;
    info!(
        key = %settings.key,
        listen = %settings.listen.join(", "),
        service = %settings.service,
        workers = settings.workers,
        "gateway ready"
    );
    while node.wait(Duration::from_millis(200)).is_ok() {}
    info!("termination requested: closing the gateway");
    // Undeclaring the queryable drops its callback and with it the outbox:
    // the workers finish what is queued, then see it closed.
    let _ = token.undeclare().wait();
    let _ = queryable.undeclare().wait();
    for w in workers {
        let _ = w.join();
    }
    let _ = session.close().wait();
    Ok(())
}

/// The queryable's callback (a Zenoh thread): hand the query to a worker,
/// or answer `Busy` when every worker is busy and the backlog is full.
fn enqueue(queue: &Outbox<Query>, query: Query) {
    if let Err(query) = queue.offer(query) {
        let id = request_id(&query);
        reply(
            &query,
            &GoalResponse::new(id, Status::Busy, "gateway queue full; retry later"),
        );
    }
}

fn request_id(query: &Query) -> u64 {
    query.payload().map_or(0, |p| frame::request_id_of(&p.to_bytes()))
}

/// A worker: its own daemon connection, one query at a time.
fn work(jobs: &Inbox<Query>, service: &str, timeout: Duration) {
    let mut forwarder = Forwarder::new(service, timeout);
    // Ends when the queryable (and with it the outbox) is gone.
    while let Some(query) = jobs.next() {
        // Borrowed from the query when its payload is contiguous: no copy.
        let payload = query.payload().map(|p| p.to_bytes());
        let response = forwarder.answer(payload.as_deref().unwrap_or_default());
        match response.status() {
            Some(Status::Ok) => debug!(request_id = response.request_id, "answered"),
            status => warn!(
                request_id = response.request_id,
                status = ?status,
                message = response.message(),
                "request failed"
            ),
        }
        reply(&query, &response);
    }
}

fn reply(query: &Query, response: &GoalResponse) {
    if let Err(e) = query
        .reply(query.key_expr().clone(), frame::encode_response(response))
        .wait()
    {
        // The querier left (timed out or closed): nothing to answer to.
        debug!(request_id = response.request_id, "reply not sent: {e}");
    }
}
