//! lhgd-client: the library a controller links to ask `lhgd-daemon` for goal poses.
//!
//! ```no_run
//! use lhgd_client::{Client, ClientConfig, GoalQuery};
//! let client = Client::connect(&ClientConfig::default())?;
//! let cloud: Vec<[f32; 3]> = vec![[0.3, 0.1, 0.05]; 1024]; // the observed mug, world frame
//! let answer = client.plan(&GoalQuery::new("rack_height", "place the mug on the higher rack", cloud))?;
//! if let Some(best) = answer.best() {
//!     println!("goal pose {:?} in {} µs", best.goal, answer.round_trip_us);
//! }
//! # Ok::<(), lhgd_client::ClientError>(())
//! ```
//!
//! `query` holds the plain types and the checks run before sending (the
//! same wire checks the daemon runs); `transport` the connection and its
//! errors, over `local` (iceoryx2 shared memory, this host) or, with the
//! `zenoh` feature, `remote` (Zenoh to an `lhgd-gateway` on another host).
//! The client never links burn or parry: only `lhgd-shared`, iceoryx2 and
//! (optionally) Zenoh.

mod local;
mod query;
#[cfg(feature = "zenoh")]
mod remote;
mod transport;

pub use lhgd_shared::wire::{Point, WireTimings};
pub use lhgd_shared::{PoseWire, Status, limits};
pub use query::{Candidate, GoalAnswer, GoalQuery, Instruction, RequestError};
#[cfg(feature = "zenoh")]
pub use transport::ZenohEndpoint;
pub use transport::{Client, ClientConfig, ClientError, InFlight, Loan, Transport};
