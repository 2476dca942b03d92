//! One request frame in, one response frame out.
//!
//! The frame is split into header and points ([`lhgd_shared::frame`]), its
//! version checked, and sent unchanged to the daemon except for the
//! listener id, which is always the gateway's own: a remote peer cannot
//! name (and so wake) a local client's listener. Every other field is
//! checked by the daemon, so a remote request gets exactly the status a
//! local one would. What can go wrong between gateway and daemon maps to a
//! status too ([`Forwarder::answer`] never fails): the caller always has an
//! answer to reply with.

use std::time::Duration;

use lhgd_client::{Client, ClientConfig, ClientError};
use lhgd_shared::wire::GoalResponse;
use lhgd_shared::{Status, WIRE_VERSION, frame, limits};

/// A worker's connection to the daemon, opened on first use and reopened
/// after the daemon went away (so a daemon restart heals by itself).
pub struct Forwarder {
    config: ClientConfig,
    client: Option<Client>,
}

impl Forwarder {
    /// Forwards to the daemon serving `service`, waiting ≤ `timeout` per answer.
    pub fn new(service: &str, timeout: Duration) -> Forwarder {
        Forwarder {
            config: ClientConfig {
                service: service.into(),
                timeout,
                max_points: limits::MAX_POINTS,
                ..ClientConfig::default()
            },
            client: None,
        }
    }

    /// Whether a daemon connection is open now.
    pub fn connected(&self) -> bool {
        self.client.is_some()
    }

    /// The daemon's answer to `frame`, or the status saying why there is none.
    pub fn answer(&mut self, request: &[u8]) -> GoalResponse {
        let id = frame::request_id_of(request);
        let (mut header, cloud) = match frame::decode_request(request) {
            Ok(parts) => parts,
            Err(e) => return GoalResponse::new(id, e.status, &e.message),
        };
        if header.version != WIRE_VERSION {
            return GoalResponse::new(
                id,
                Status::VersionMismatch,
                &format!(
                    "request is wire version {}, this gateway speaks {WIRE_VERSION}; rebuild the client",
                    header.version
                ),
            );
        }
        // The gateway's own listener (send_header fills in 0).
        header.set_listener(0);
        // A connection kept from before a daemon restart reaches the dead
        // daemon's service and fails at once with DaemonGone; one fresh
        // connection then reaches the new daemon. Resending is safe: the
        // same request (same seed) gets the same answer.
        let mut fresh = self.client.is_none();
        let (client, result) = loop {
            let client = match self.client.take() {
                Some(c) => c,
                None => match Client::connect(&self.config) {
                    Ok(c) => c,
                    Err(e) => return unavailable(id, &e),
                },
            };
            let result = client.send_header(header, &cloud);
            let gone = matches!(
                result,
                Err(ClientError::DaemonGone { .. } | ClientError::DaemonNotRunning { .. })
            );
            if gone && !fresh {
                fresh = true;
                continue;
            }
            break (client, result);
        };
        match result {
            Ok(response) => {
                self.client = Some(client);
                response
            }
            // The daemon is gone: drop the connection, reopen next time.
            Err(e @ (ClientError::DaemonGone { .. } | ClientError::DaemonNotRunning { .. })) => {
                unavailable(id, &e)
            }
            Err(e) => {
                let status = match &e {
                    ClientError::Timeout { .. } => Status::DeadlineExceeded,
                    ClientError::TooManyClients { .. } | ClientError::Busy { .. } => Status::Busy,
                    ClientError::Invalid(r) => r.status,
                    ClientError::Incompatible { .. } | ClientError::VersionMismatch { .. } => {
                        Status::VersionMismatch
                    }
                    _ => Status::Internal,
                };
                // A transport fault may have left the connection unusable.
                if !matches!(status, Status::Internal | Status::VersionMismatch) {
                    self.client = Some(client);
                }
                GoalResponse::new(id, status, &format!("gateway: {e}"))
            }
        }
    }
}

fn unavailable(request_id: u64, e: &ClientError) -> GoalResponse {
    GoalResponse::new(request_id, Status::DaemonUnavailable, &format!("gateway: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use lhgd_shared::wire::RequestHeader;

    fn nowhere() -> Forwarder {
        Forwarder::new(
            &format!("lhgd-test/gateway-nowhere-{}", std::process::id()),
            Duration::from_millis(200),
        )
    }

    fn request(version: u16) -> Vec<u8> {
        let mut h = RequestHeader {
            version,
            request_id: 77,
            ..RequestHeader::default()
        };
        h.set_rack("rack_height").unwrap();
        h.set_instruction("place the mug on the higher rack").unwrap();
        frame::encode_request(&h, &[[0.3, 0.0, 0.1]; 64])
    }

    #[test]
    fn without_a_daemon_the_answer_is_daemon_unavailable_and_says_so() {
        let mut f = nowhere();
        let r = f.answer(&request(WIRE_VERSION));
        assert_eq!(r.status(), Some(Status::DaemonUnavailable));
        assert_eq!(r.request_id, 77);
        assert!(r.message().contains("no lhgd-daemon serves"), "{}", r.message());
        assert!(!f.connected());
    }

    #[test]
    fn a_malformed_or_foreign_frame_gets_its_status_before_any_daemon_is_asked() {
        let mut f = nowhere();
        let r = f.answer(&request(WIRE_VERSION + 1));
        assert_eq!(r.status(), Some(Status::VersionMismatch));
        assert_eq!(r.request_id, 77);
        let r = f.answer(&request(WIRE_VERSION)[..1000]);
        assert_eq!(r.status(), Some(Status::BadParameter));
        assert!(r.message().contains("1968-byte header"), "{}", r.message());
        assert_eq!(f.answer(&[]).status(), Some(Status::BadParameter));
    }
}
