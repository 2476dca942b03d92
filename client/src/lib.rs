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
//! same wire checks the daemon runs); `transport` the iceoryx2 connection.
//! The client never links burn or parry: only `lhgd-shared` and iceoryx2.

mod query;
mod transport;

pub use lhgd_shared::wire::{Point, WireTimings};
pub use lhgd_shared::{PoseWire, Status, limits};
pub use query::{Candidate, GoalAnswer, GoalQuery, Instruction, RequestError};
pub use transport::{Client, ClientConfig, ClientError, InFlight, Loan};
