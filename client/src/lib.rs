//! lhgd-client: the library a controller links to ask `lhgd-daemon` for goal poses.
//!
//! This first part is the request a controller builds and the checks it can
//! run before anything is sent (the daemon re-checks everything; checking here
//! gives the controller the error without a round trip). The iceoryx2
//! transport lands with issue #7. The client never links burn or parry.

use lhgd_shared::{PoseWire, Status, limits};

/// What a controller asks: "where should this mug go on that rack?"
#[derive(Debug, Clone, PartialEq)]
pub struct GoalRequest {
    /// Rack id as configured in the daemon.
    pub rack: String,
    /// World pose of the rack frame.
    pub rack_pose: PoseWire,
    /// World pose of the mug frame now, if the controller knows it (DESIGN §3).
    pub mug_pose: Option<PoseWire>,
    /// A known mug id (its mesh then serves the collision checks).
    pub known_mug: Option<String>,
    /// E.g. "place the mug on the higher rack".
    pub instruction: String,
    /// Observed mug cloud, world frame, metres.
    pub cloud: Vec<[f32; 3]>,
    /// Number of candidates wanted.
    pub k: usize,
    /// Seed of the sampler: the same seed gives the same poses.
    pub seed: u64,
}

/// A request the client refuses to send, with the status the daemon would answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{status:?}: {message}")]
pub struct RequestError {
    pub status: Status,
    pub message: String,
}

fn fail(status: Status, message: String) -> Result<(), RequestError> {
    Err(RequestError { status, message })
}

fn check_pose(name: &str, p: &PoseWire) -> Result<(), RequestError> {
    if p.iter().any(|v| !v.is_finite()) {
        return fail(Status::NonFinite, format!("{name} has a non-finite value: {p:?}"));
    }
    let norm = (p[3] * p[3] + p[4] * p[4] + p[5] * p[5] + p[6] * p[6]).sqrt();
    if (norm - 1.0).abs() > 1e-3 {
        return fail(
            Status::NotUnitQuaternion,
            format!("{name} quaternion [qw, qx, qy, qz] has norm {norm:.6}; normalise it"),
        );
    }
    Ok(())
}

impl GoalRequest {
    /// The checks that need no knowledge of the daemon's racks or model.
    pub fn validate(&self) -> Result<(), RequestError> {
        let n = self.cloud.len();
        if n > limits::MAX_POINTS {
            return fail(
                Status::TooLarge,
                format!("{n} points, at most {}", limits::MAX_POINTS),
            );
        }
        if n < limits::MIN_POINTS {
            return fail(
                Status::TooFewPoints,
                format!("{n} points, at least {}", limits::MIN_POINTS),
            );
        }
        if let Some(i) = self.cloud.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
            return fail(
                Status::NonFinite,
                format!("cloud point {i} is {:?}", self.cloud[i]),
            );
        }
        check_pose("rack_pose", &self.rack_pose)?;
        if let Some(p) = &self.mug_pose {
            check_pose("mug_pose", p)?;
        }
        if self.k == 0 || self.k > limits::MAX_K {
            return fail(
                Status::BadParameter,
                format!("k = {}, must be in 1..={}", self.k, limits::MAX_K),
            );
        }
        if self.instruction.len() > limits::MAX_INSTRUCTION_BYTES {
            return fail(
                Status::TooLarge,
                format!(
                    "instruction is {} bytes, at most {}",
                    self.instruction.len(),
                    limits::MAX_INSTRUCTION_BYTES
                ),
            );
        }
        for (what, id) in [("rack", Some(&self.rack)), ("known_mug", self.known_mug.as_ref())] {
            if let Some(id) = id
                && (id.is_empty() || id.len() > limits::MAX_ID_BYTES)
            {
                return fail(
                    Status::TooLarge,
                    format!("{what} id must be 1..={} bytes", limits::MAX_ID_BYTES),
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good() -> GoalRequest {
        GoalRequest {
            rack: "rack_height".into(),
            rack_pose: [0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            mug_pose: Some([0.2, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0]),
            known_mug: None,
            instruction: "place the mug on the higher rack".into(),
            cloud: vec![[0.01, 0.02, 0.03]; 1024],
            k: 8,
            seed: 1,
        }
    }

    #[test]
    fn a_good_request_passes() {
        assert_eq!(good().validate(), Ok(()));
    }

    #[test]
    fn each_defect_gets_its_status() {
        let status = |r: GoalRequest| r.validate().unwrap_err().status;
        let mut r = good();
        r.cloud[17][1] = f32::NAN;
        assert_eq!(status(r), Status::NonFinite);
        let mut r = good();
        r.cloud.truncate(10);
        assert_eq!(status(r), Status::TooFewPoints);
        let mut r = good();
        r.cloud = vec![[0.0; 3]; limits::MAX_POINTS + 1];
        assert_eq!(status(r), Status::TooLarge);
        let mut r = good();
        r.mug_pose = Some([0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0]);
        assert_eq!(status(r), Status::NotUnitQuaternion);
        let mut r = good();
        r.rack_pose[0] = f32::INFINITY;
        assert_eq!(status(r), Status::NonFinite);
        let mut r = good();
        r.k = 0;
        assert_eq!(status(r), Status::BadParameter);
        let mut r = good();
        r.instruction = "x".repeat(limits::MAX_INSTRUCTION_BYTES + 1);
        assert_eq!(status(r), Status::TooLarge);
        let mut r = good();
        r.known_mug = Some(String::new());
        assert_eq!(status(r), Status::TooLarge);
    }
}
