//! The Zenoh link: a daemon on another host, reached through its
//! `lhgd-gateway` (docs/WIRE.md "Over Zenoh").
//!
//! A request is one Zenoh query on the gateway's key expression whose
//! payload is the request frame ([`lhgd_shared::frame`]: the shared-memory
//! layout, header then points); the gateway replies with the response frame.
//! The session runs in Zenoh's client mode: it connects to the configured
//! endpoints and listens on nothing, and multicast scouting is off, so it
//! talks only to the addresses it is given.

use std::time::{Duration, Instant};

use lhgd_shared::frame;
use lhgd_shared::wire::{GoalResponse, Point, RequestHeader};
use zenoh::Wait;
use zenoh::handlers::FifoChannelHandler;
use zenoh::query::{ConsolidationMode, QueryTarget, Reply};

use crate::transport::{ClientConfig, ClientError, ZenohEndpoint};

/// A query in flight: its replies arrive on this channel, which closes when
/// the query is finalised (answered, timed out, or no gateway matched).
pub(crate) type Pending = FifoChannelHandler<Reply>;

/// How long `connect` waits for the gateway's liveliness token.
const GATEWAY_PROBE: Duration = Duration::from_secs(2);

pub(crate) struct ZenohLink {
    endpoint: ZenohEndpoint,
    timeout: Duration,
    session: zenoh::Session,
}

/// The Zenoh configuration of a client session for `endpoint`: its config
/// file (if any) with the mode, endpoints and scouting set on top.
pub(crate) fn session_config(endpoint: &ZenohEndpoint) -> Result<zenoh::Config, ClientError> {
    let bad = |detail: String| ClientError::GatewayUnreachable {
        endpoint: endpoint.describe(),
        detail,
    };
    let mut config = match &endpoint.config_file {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| bad(format!("reading the Zenoh config {}: {e}", path.display())))?,
        None => zenoh::Config::default(),
    };
    let connect = serde_json_list(&endpoint.connect);
    for (key, value) in [
        ("mode", "\"client\"".to_string()),
        ("connect/endpoints", connect),
        // Talk only to the given endpoints: no multicast discovery.
        ("scouting/multicast/enabled", "false".to_string()),
    ] {
        config
            .insert_json5(key, &value)
            .map_err(|e| bad(format!("Zenoh config `{key}` = {value}: {e}")))?;
    }
    Ok(config)
}

/// `["tcp/127.0.0.1:7447", …]` as a JSON5 list (endpoints hold no quotes:
/// zenoh rejects such a locator anyway, but escape them to stay well formed).
pub(crate) fn serde_json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items
        .iter()
        .map(|s| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\"")))
        .collect();
    format!("[{}]", quoted.join(", "))
}

impl ZenohLink {
    /// Opens a Zenoh session to the gateway's endpoints and checks that a
    /// gateway serves the key (its liveliness token).
    pub(crate) fn connect(config: &ClientConfig, endpoint: &ZenohEndpoint) -> Result<ZenohLink, ClientError> {
        if endpoint.connect.is_empty() {
            return Err(ClientError::GatewayUnreachable {
                endpoint: endpoint.describe(),
                detail: "no endpoint to connect to (ZenohEndpoint::connect is empty)".into(),
            });
        }
        zenoh::key_expr::KeyExpr::try_from(endpoint.key.as_str()).map_err(|e| {
            ClientError::GatewayUnreachable {
                endpoint: endpoint.describe(),
                detail: format!("`{}` is not a Zenoh key expression: {e}", endpoint.key),
            }
        })?;
        let session =
            zenoh::open(session_config(endpoint)?)
                .wait()
                .map_err(|e| ClientError::GatewayUnreachable {
                    endpoint: endpoint.describe(),
                    detail: e.to_string(),
                })?;
        let link = ZenohLink {
            endpoint: endpoint.clone(),
            timeout: config.timeout,
            session,
        };
        if !link.gateway_alive(GATEWAY_PROBE.min(config.timeout.max(Duration::from_millis(200))))? {
            return Err(ClientError::NoGateway {
                key: endpoint.key.clone(),
                endpoint: endpoint.describe(),
            });
        }
        Ok(link)
    }

    /// Whether a gateway's liveliness token is on the key within `wait`.
    fn gateway_alive(&self, wait: Duration) -> Result<bool, ClientError> {
        let replies = self
            .session
            .liveliness()
            .get(self.endpoint.key.as_str())
            .timeout(wait)
            .wait()
            .map_err(|e| ClientError::Transport {
                what: "asking for the gateway's liveliness",
                source: e,
            })?;
        // The channel closes when the liveliness query ends.
        while let Ok(reply) = replies.recv() {
            if reply.result().is_ok() {
                return Ok(true);
            }
        }
        Ok(false)
    }

    pub(crate) fn send(&self, header: &RequestHeader, cloud: &[Point]) -> Result<Pending, ClientError> {
        self.session
            .get(self.endpoint.key.as_str())
            .payload(frame::encode_request(header, cloud))
            .target(QueryTarget::BestMatching)
            // Each reply is a whole answer: take the first, merge nothing.
            .consolidation(ConsolidationMode::None)
            .timeout(self.timeout)
            .wait()
            .map_err(|e| ClientError::Transport {
                what: "sending the Zenoh query",
                source: e,
            })
    }

    /// Blocks until the gateway's answer to `request_id`, the timeout, or
    /// the query's end without an answer (no gateway on the key any more).
    pub(crate) fn wait<T>(
        &self,
        pending: &Pending,
        request_id: u64,
        start: Instant,
        read: impl FnOnce(&GoalResponse) -> T,
    ) -> Result<T, ClientError> {
        let deadline = start + self.timeout;
        // Zenoh's own query timeout has our length: a query that ends (or
        // answers with an error) this close to our deadline timed out.
        let timed_out = || Instant::now() + Duration::from_millis(5) >= deadline;
        let timeout = || ClientError::Timeout {
            request_id,
            after: self.timeout,
        };
        loop {
            match pending.recv_deadline(deadline) {
                Ok(Some(reply)) => match reply.result() {
                    Ok(sample) => {
                        let response = frame::decode_response(&sample.payload().to_bytes()).map_err(|e| {
                            ClientError::Incompatible {
                                service: self.endpoint.key.clone(),
                                detail: e.message,
                            }
                        })?;
                        if response.request_id == request_id {
                            return Ok(read(&response));
                        }
                    }
                    // Zenoh ends a query that outlived its timeout with an
                    // error reply of its own.
                    Err(_) if timed_out() => return Err(timeout()),
                    Err(e) => {
                        return Err(ClientError::Transport {
                            what: "the gateway's reply",
                            source: String::from_utf8_lossy(&e.payload().to_bytes())
                                .into_owned()
                                .into(),
                        });
                    }
                },
                Ok(None) => return Err(timeout()),
                // The query ended without our answer: Zenoh's own timeout
                // or nobody serves the key.
                Err(_) if timed_out() => return Err(timeout()),
                Err(_) => {
                    return Err(ClientError::GatewayGone {
                        key: self.endpoint.key.clone(),
                    });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_become_a_json5_list() {
        assert_eq!(serde_json_list(&[]), "[]");
        assert_eq!(
            serde_json_list(&["tcp/127.0.0.1:7447".into(), "tcp/[::1]:7448".into()]),
            r#"["tcp/127.0.0.1:7447", "tcp/[::1]:7448"]"#
        );
        assert_eq!(serde_json_list(&["a\"b".into()]), r#"["a\"b"]"#);
    }

    #[test]
    fn a_client_session_connects_only_where_told_and_never_listens() {
        let e = ZenohEndpoint::new("lhgd/box/goal_pose", "tcp/127.0.0.1:7447");
        let c = session_config(&e).unwrap();
        let get = |k: &str| c.get_json(k).unwrap();
        assert_eq!(get("mode"), "\"client\"");
        assert_eq!(get("connect/endpoints"), r#"["tcp/127.0.0.1:7447"]"#);
        assert_eq!(get("scouting/multicast/enabled"), "false");
    }
}
