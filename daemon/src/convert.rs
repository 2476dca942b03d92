//! Between the wire and the engine: a decoded request becomes a
//! [`GoalQuery`]; a [`GoalAnswer`] or a [`PlanError`] becomes a [`GoalResponse`].
//! No checks live here beyond the two the daemon's configuration adds
//! (default K, the configured step count): the wire checks are in
//! `lhgd_shared::wire`, the semantic ones in the engine's pipeline.

use std::time::{Duration, Instant};

use lhgd_engine::geometry::{Pose, Vec3, pose_from_array, pose_to_array};
use lhgd_engine::pipeline::{GoalAnswer, GoalQuery, Instruction, PlanError};
use lhgd_shared::Status;
use lhgd_shared::wire::{ANY_HOOK, DecodedRequest, GoalResponse, WireCandidate, WireError, WireInstruction};

/// What the daemon's config adds to a request.
#[derive(Debug, Clone, Copy)]
pub struct Defaults {
    pub k: usize,
    pub steps: usize,
}

fn pose(what: &str, a: [f32; 7]) -> Result<Pose, WireError> {
    // The wire check already passed; this only fails on a bug, named as such.
    pose_from_array(a).map_err(|e| WireError {
        status: Status::Internal,
        message: format!("{what}: {e}"),
    })
}

/// The wire's absolute deadline (ns since the Unix epoch, read at `now_ns`)
/// as an instant of the monotonic clock measured from `received`. A deadline
/// too far ahead to represent is no deadline.
pub fn deadline_instant(deadline_unix_ns: u64, received: Instant, now_ns: u64) -> Option<Instant> {
    received.checked_add(Duration::from_nanos(deadline_unix_ns.saturating_sub(now_ns)))
}

/// A decoded request as an engine query (the cloud is copied out of shared
/// memory once, into the engine's point type); `received`/`now_ns` are the
/// receipt time on the monotonic and the wall clock, for the deadline.
pub fn to_query(
    d: &DecodedRequest<'_>,
    defaults: Defaults,
    received: Instant,
    now_ns: u64,
) -> Result<GoalQuery, WireError> {
    if let Some(s) = d.steps
        && s != defaults.steps
    {
        return Err(WireError {
            status: Status::BadParameter,
            message: format!(
                "steps = {s}: this daemon runs {} reverse steps (diffusion.steps); send 0",
                defaults.steps
            ),
        });
    }
    Ok(GoalQuery {
        rack: d.rack.to_string(),
        rack_pose: pose("rack_pose", d.rack_pose)?,
        mug_pose: d.mug_pose.map(|p| pose("mug_pose", p)).transpose()?,
        known_mug: d.known_mug.map(str::to_string),
        instruction: match d.instruction {
            WireInstruction::Text(t) => Instruction::Text(t.to_string()),
            WireInstruction::Embedding(e) => Instruction::Embedding(e.to_vec()),
        },
        cloud: d.cloud.iter().map(|&p| Vec3::from_array(p)).collect(),
        k: d.k.unwrap_or(defaults.k),
        seed: d.seed,
        skip_gdc: d.skip_gdc,
        deadline: d
            .deadline_unix_ns
            .and_then(|ns| deadline_instant(ns, received, now_ns)),
    })
}

/// The response for a failed request.
pub fn error_response(request_id: u64, status: Status, message: &str) -> GoalResponse {
    GoalResponse::new(request_id, status, message)
}

/// The response for a planning error.
pub fn plan_error_response(request_id: u64, e: &PlanError) -> GoalResponse {
    error_response(request_id, e.status(), &e.to_string())
}

/// The response for an answer; `hooks` are the rack's hook labels, in order.
pub fn answer_response(request_id: u64, a: &GoalAnswer, hooks: &[String]) -> GoalResponse {
    let mut r = GoalResponse::new(request_id, Status::Ok, "");
    let n = a.candidates.len().min(r.candidates.len());
    for (slot, c) in r.candidates.iter_mut().zip(&a.candidates[..n]) {
        *slot = WireCandidate {
            goal: pose_to_array(&c.goal),
            delta: pose_to_array(&c.delta),
            c_gdc: c.c_gdc,
            iterations: c.iterations.min(u16::MAX as usize) as u16,
            overlap: c.overlap as u8,
            hook: c.hook.min(ANY_HOOK as usize - 1) as u8,
        };
    }
    r.count = n as u16;
    if let Some(label) = &a.hook {
        r.hook = hooks
            .iter()
            .position(|h| h == label)
            .map_or(ANY_HOOK, |i| i as u8);
        r.set_hook_label(label);
    }
    let t = &a.timings;
    let us = |v: u64| v.min(u32::MAX as u64) as u32;
    r.timings.validate_us = us(t.validate_us);
    r.timings.encode_us = us(t.encode_us);
    r.timings.diffusion_us = us(t.diffusion_us);
    r.timings.gdc_us = us(t.gdc_us);
    if !a.handle_seen {
        r.timings.answer_flags |= lhgd_shared::wire::answer_flags::HANDLE_NOT_SEEN;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use lhgd_engine::pipeline::{Candidate, Timings};
    use lhgd_shared::limits;
    use lhgd_shared::wire::RequestHeader;

    const DEFAULTS: Defaults = Defaults { k: 32, steps: 50 };

    fn header() -> RequestHeader {
        let mut h = RequestHeader::default();
        h.set_rack("rack_height").unwrap();
        h.set_instruction("place the mug on the lower rack").unwrap();
        h
    }

    #[test]
    fn k_and_steps_fall_back_to_the_config() {
        let h = header();
        let cloud = vec![[0.0, 0.0, 0.1]; 100];
        let d = h.decode(&cloud, limits::MAX_POINTS).unwrap();
        let q = to_query(&d, DEFAULTS, Instant::now(), 0).unwrap();
        assert_eq!(q.k, 32);
        assert_eq!(q.mug_pose, None);
        assert_eq!(q.cloud.len(), 100);
        assert_eq!(q.cloud[3], Vec3::new(0.0, 0.0, 0.1));
        let mut h = header();
        h.steps = 10;
        let d = h.decode(&cloud, limits::MAX_POINTS).unwrap();
        assert_eq!(
            to_query(&d, DEFAULTS, Instant::now(), 0).unwrap_err().status,
            Status::BadParameter
        );
        h.steps = 50;
        let d = h.decode(&cloud, limits::MAX_POINTS).unwrap();
        assert!(to_query(&d, DEFAULTS, Instant::now(), 0).is_ok());
    }

    #[test]
    fn deadlines_map_onto_the_monotonic_clock() {
        let t = Instant::now();
        assert_eq!(
            deadline_instant(1_500, t, 1_000),
            Some(t + Duration::from_nanos(500))
        );
        // Already past: due at receipt.
        assert_eq!(deadline_instant(10, t, 1_000), Some(t));
        // Centuries ahead cannot overflow the clock; it is no deadline.
        assert!(deadline_instant(u64::MAX, t, 0).is_none_or(|d| d > t));
        let mut h = header();
        h.deadline_unix_ns = 2_000_000_000;
        let cloud = vec![[0.0, 0.0, 0.1]; 100];
        let d = h.decode(&cloud, limits::MAX_POINTS).unwrap();
        let q = to_query(&d, DEFAULTS, t, 1_000_000_000).unwrap();
        assert_eq!(q.deadline, Some(t + Duration::from_secs(1)));
    }

    #[test]
    fn answers_keep_rank_order_and_name_the_hook() {
        let p = |x: f32| {
            lhgd_engine::geometry::pose(lhgd_engine::geometry::Rot::IDENTITY, Vec3::new(x, 0.0, 0.0))
        };
        let a = GoalAnswer {
            candidates: (0..3)
                .map(|i| Candidate {
                    goal: p(i as f32),
                    delta: p(-(i as f32)),
                    c_gdc: i as f32 * 0.1,
                    overlap: i == 2,
                    iterations: 7,
                    hook: 1,
                })
                .collect(),
            hook: Some("lower".into()),
            handle_seen: true,
            timings: Timings {
                diffusion_us: 1234,
                ..Timings::default()
            },
        };
        let r = answer_response(9, &a, &["higher".into(), "lower".into()]);
        assert_eq!(r.status(), Some(Status::Ok));
        assert_eq!(r.request_id, 9);
        assert_eq!(r.candidates().len(), 3);
        assert_eq!(r.candidates()[2].goal[0], 2.0);
        assert_eq!(r.candidates()[2].overlap, 1);
        assert_eq!(r.hook, 1);
        assert_eq!(r.hook_label(), "lower");
        assert_eq!(r.timings.diffusion_us, 1234);
        assert_eq!(r.timings.answer_flags, 0);
        let hidden = answer_response(
            9,
            &GoalAnswer {
                handle_seen: false,
                ..a
            },
            &[],
        );
        assert_eq!(
            hidden.timings.answer_flags,
            lhgd_shared::wire::answer_flags::HANDLE_NOT_SEEN
        );
    }
}
