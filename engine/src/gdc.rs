//! Gravity-drop-coverage target-state correction (paper §V-C, DESIGN §9).
//!
//! For each candidate goal pose (mug frame in the rack frame):
//! 1. while it overlaps the rack and fewer than `max_iters` iterations ran,
//!    re-noise *only its translation* with the DDPM forward step at t_c
//!    (β_start = 3e-5 m²), drawing `proposals` per iteration and keeping the
//!    least overlapping (1 proposal reproduces the paper);
//! 2. score C_GDC = max over z ∈ [0, z_max] of Vol(R ∩ M(z)) / Vol(R), with M(z)
//!    the mug lowered by z along world −z, on voxel samples;
//! 3. rank: non-overlapping first, then C_GDC descending.
//!
//! An unknown mug's completed model goes beyond the paper: before step 1, an
//! overlapping prediction whose hook crosses the model's handle plane at its
//! opening is slid along that hook and centred in the opening ([`centred`]),
//! and the first such placement free of the rack and still threaded is the
//! answer; and its ranking puts threaded candidates before C_GDC ([`rank`]),
//! or, when the cloud hid the handle, the candidates that agree on where the
//! hook crosses the handle's plane ([`agreement`], [`rank_for`]).
//!
//! Re-noising starts from the network's prediction at every iteration (a
//! Gaussian search of σ ≈ 5.5 mm around it at t_c = 1), not from the previous
//! proposal: a random walk would drift centimetres from the prediction in 100
//! iterations.
//!
//! Candidates are independent and scored in parallel (rayon); each has its own
//! RNG stream derived from the request seed, so results do not depend on the
//! thread count.

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::completion::CompletedMug;
use crate::geometry::{Pose, Real, Vec3, compose, placed_box};
use crate::scene::solid::Solid;
use crate::scene::{Mug, Rack};
use crate::schedule::ScheduleError;
use crate::schedule::hybrid::TranslationRenoise;

pub mod agreement;
mod rotated;
pub use rotated::RotatedRack;

/// GDC settings: the daemon's `[gdc]` table deserialises into this directly
/// (missing keys take the defaults, unknown keys are an error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GdcParams {
    /// Correction iterations per candidate at most (an unknown mug's
    /// correction may test its proposals a second time, without the model's
    /// noise margin, see `Correction`; its count then runs to twice this).
    pub max_iters: usize,
    /// Correction timestep t_c: a step of the re-noising schedule
    /// (1..=[`TranslationRenoise::STEPS`]), not of the reverse diffusion.
    pub t_c: usize,
    /// β_start of the re-noising schedule (m²).
    pub beta_start: f64,
    /// Proposals per iteration (1 = the paper).
    pub proposals: usize,
    /// Largest drop searched by C_GDC (m), and its step.
    pub z_max: Real,
    pub z_step: Real,
    /// Overlap tolerance (m), as in the success test.
    pub tolerance: Real,
    /// How far an unknown mug's completed model is grown to cover sensor
    /// noise (m, [`crate::completion`]): one σ of a 1 mm depth camera by
    /// default. Since the handle's centreline and radius are fitted (not
    /// leaned outward per point), the model is unbiased, and GDC stopping at
    /// its surface left half of the contacts over the success test's 0.5 mm;
    /// 1 mm of growth makes GDC leave that gap (EVAL.md, paired: +4.8 points
    /// on unseen instances).
    pub unknown_mug_margin: Real,
    /// Refit an unknown mug's body axis to its wall before completing it
    /// (`completion::refit`), and the handle plane's turn about that axis
    /// with the handle's loop (`completion::param_loop`): right for a frame
    /// that is estimated or measured (a few degrees / millimetres off);
    /// `false` trusts a frame known exactly.
    pub unknown_mug_refit_axis: bool,
}

impl Default for GdcParams {
    fn default() -> Self {
        GdcParams {
            max_iters: 100,
            t_c: 1,
            beta_start: TranslationRenoise::DEFAULT_BETA_START,
            proposals: 1,
            z_max: 0.05,
            z_step: 0.002,
            tolerance: crate::scene::success::OVERLAP_TOL,
            unknown_mug_margin: 0.001,
            unknown_mug_refit_axis: true,
        }
    }
}

/// Spacing of the mug's solid samples for C_GDC (m). Coarser than the rack's
/// 2 mm grid: 8× fewer points, and C_GDC only ranks candidates.
pub const MUG_SAMPLE_CELL: Real = 0.004;

/// The mug as GDC sees it.
#[derive(Debug, Clone)]
pub enum MugModel {
    /// A known mug: its exact solid and its solid samples (mug frame).
    Known {
        solid: Solid,
        samples: Vec<Vec3>,
        cell: Real,
    },
    /// An unknown mug: its observed cloud completed into a body of revolution
    /// and a mirror-symmetric handle ([`crate::completion`]), tested against
    /// the rack's surface samples; `samples` are its outer layer for C_GDC.
    Completed {
        mug: Box<CompletedMug>,
        samples: Vec<Vec3>,
    },
}

/// Thickness of the completed mug's layer that C_GDC samples (m): a real
/// mug's wall and handle tube are thinner than this, its cavity empty.
const COMPLETED_LAYER: Real = 0.006;

impl MugModel {
    pub fn known(mug: &Mug) -> MugModel {
        let grid = mug.solid.voxelize(MUG_SAMPLE_CELL);
        MugModel::Known {
            solid: mug.solid.clone(),
            samples: grid.occupied_centres(),
            cell: MUG_SAMPLE_CELL,
        }
    }

    /// An unknown mug from its cloud in the mug frame, grown by `margin` (m)
    /// for sensor noise; `None` when too few points survive outlier rejection.
    pub fn completed(cloud: &[Vec3], margin: Real) -> Option<MugModel> {
        Some(Self::of_completed(CompletedMug::from_cloud(cloud, margin)?))
    }

    /// An unknown mug from its cloud in the mug frame, as GDC's `params` say
    /// (margin; refit of the body axis, or the given frame trusted), expressed in the frame the completion built it in
    /// ([`CompletedMug::rebased`]), and that frame as a pose in the cloud's
    /// frame (the identity when the frame is trusted). `None` when too few
    /// points survive outlier rejection.
    pub fn completed_in_own_frame(cloud: &[Vec3], params: &GdcParams) -> Option<(Pose, MugModel)> {
        let mug = if params.unknown_mug_refit_axis {
            CompletedMug::from_cloud(cloud, params.unknown_mug_margin)
        } else {
            CompletedMug::from_cloud_in_given_frame(cloud, params.unknown_mug_margin)
        };
        let (frame, mug) = mug?.rebased();
        Some((frame, Self::of_completed(mug)))
    }

    /// GDC's model of an already completed unknown mug.
    pub fn of_completed(mug: CompletedMug) -> MugModel {
        let samples = mug.layer_samples(MUG_SAMPLE_CELL, COMPLETED_LAYER);
        MugModel::Completed {
            mug: Box::new(mug),
            samples,
        }
    }

    /// Volume each sample stands for (m³).
    fn sample_volume(&self) -> Real {
        match self {
            MugModel::Known { cell, .. } => cell.powi(3),
            MugModel::Completed { .. } => MUG_SAMPLE_CELL.powi(3),
        }
    }

    fn samples(&self) -> &[Vec3] {
        match self {
            MugModel::Known { samples, .. } | MugModel::Completed { samples, .. } => samples,
        }
    }

    /// Deepest rack surface sample inside the completed mug at `p` (rack
    /// frame); a chunk of samples whose bounding ball cannot hold a point
    /// deeper than the deepest so far is skipped
    /// ([`CompletedMug::may_be_deeper`]), which leaves the result bit for bit
    /// that of testing every sample. (Whether the depth exceeds a tolerance
    /// is [`MugModel::completed_overlap`]'s question, answered with an early stop.)
    fn completed_depth(mug: &CompletedMug, p: &Pose, rack: &Rack) -> Real {
        let to_mug = compose(&mug.to_local(), &p.inverse());
        let mut deepest: Real = 0.0;
        for chunk in &rack.surface {
            let c = to_mug.transform_point(chunk.centre);
            if !mug.may_be_deeper(c, chunk.radius, deepest) {
                continue;
            }
            for s in &chunk.points {
                let d = mug.depth_local(to_mug.transform_point(*s));
                if d > deepest {
                    deepest = d;
                }
            }
        }
        deepest
    }

    /// Overlap depth proxy (m, > `tol` means overlapping) of the mug at `p`
    /// (rack frame) against the rack.
    pub fn penetration(&self, p: &Pose, rack: &Rack) -> Real {
        match self {
            MugModel::Known { solid, .. } => solid
                .penetration(p, &rack.solid, &Pose::IDENTITY)
                .map_or(0.0, |x| x.depth),
            MugModel::Completed { mug, .. } => Self::completed_depth(mug, p, rack),
        }
    }

    /// Whether the mug at `p` (rack frame) hangs threaded on one of the
    /// rack's hooks, as far as the model can tell: a completed mug's hook
    /// centrelines against its handle's opening
    /// ([`CompletedMug::threaded_by`]); `None` for a known mug (its exact
    /// solid makes C_GDC tell it already) and for a completed one without a
    /// closed opening.
    pub fn threaded(&self, p: &Pose, rack: &Rack) -> Option<bool> {
        let MugModel::Completed { mug, .. } = self else {
            return None;
        };
        let mut any = None;
        for h in &rack.hooks {
            let t = mug.threaded_by(h.centreline.iter().map(|&c| p.inverse_transform_point(c)))?;
            if t {
                return Some(true);
            }
            any = Some(false);
        }
        any
    }

    /// Does the mug at `p` overlap the rack beyond `tol`? (Stops early.)
    pub fn overlaps(&self, p: &Pose, rack: &Rack, tol: Real) -> bool {
        self.overlap_witness(p, rack, tol, 0).is_some()
    }

    /// [`MugModel::overlaps`], testing first where `hint` (a witness an
    /// earlier call returned, or 0) says, and returning where the overlap was
    /// found: a part pair of the known solid, or a chunk of the rack's surface
    /// samples for the completed model. Whether it overlaps does not depend
    /// on `hint` (tested); only how soon the test stops does. The proposals of
    /// one candidate's correction sit millimetres apart, so most overlap
    /// where the one before did.
    pub fn overlap_witness(&self, p: &Pose, rack: &Rack, tol: Real, hint: usize) -> Option<usize> {
        match self {
            MugModel::Known { solid, .. } => {
                solid.overlapping_pair(p, &rack.solid, &Pose::IDENTITY, tol, hint)
            }
            MugModel::Completed { mug, .. } => Self::completed_overlap(mug, p, rack, tol, hint, None),
        }
    }

    /// [`MugModel::overlap_witness`] for one of a candidate's proposals,
    /// which all share the candidate's rotation: the completed model keeps
    /// the rack samples it turns into its frame in `turned` for the next
    /// proposal (the same answers, bit for bit: see [`RotatedRack`]).
    pub fn proposal_overlap_witness(
        &self,
        p: &Pose,
        rack: &Rack,
        tol: Real,
        hint: usize,
        turned: &mut RotatedRack<'_>,
    ) -> Option<usize> {
        match self {
            MugModel::Known { .. } => self.overlap_witness(p, rack, tol, hint),
            MugModel::Completed { mug, .. } => Self::completed_overlap(mug, p, rack, tol, hint, Some(turned)),
        }
    }

    /// The chunk of the rack's surface samples, tested from `first` on and
    /// wrapping round, that holds a sample deeper than `tol` inside the
    /// completed mug at `p`. The same answer as
    /// `completed_depth(..) > tol`: a chunk is skipped only when its ball
    /// cannot hold a point deeper than `tol` (from 0, the depth
    /// `completed_depth` starts at, the answer is "overlapping" at once).
    fn completed_overlap(
        mug: &CompletedMug,
        p: &Pose,
        rack: &Rack,
        tol: Real,
        first: usize,
        turned: Option<&mut RotatedRack<'_>>,
    ) -> Option<usize> {
        let n = rack.surface.len();
        if tol < 0.0 {
            return Some(first.min(n.saturating_sub(1)));
        }
        let to_mug = compose(&mug.to_local(), &p.inverse());
        // Samples turned for another rack cannot serve this one.
        let mut turned = turned.filter(|t| t.is_of(rack));
        if let Some(t) = turned.as_deref_mut() {
            t.turn_by(to_mug.rotation);
        }
        let shift = to_mug.translation;
        // Only chunks with a sample inside the model's box can hold one
        // deeper than `tol` (≥ 0): the rack's chunk grid marks those near the
        // box in the rack frame (its rotated corners' bounds); the rest are
        // skipped without a visit, in the same order as before.
        let (lo, hi) = mug.local_bounds();
        let (centre, half) = placed_box(&to_mug.inverse(), (lo + hi) * 0.5, (hi - lo) * 0.5);
        thread_local! {
            static NEAR: std::cell::RefCell<Vec<u64>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        NEAR.with_borrow_mut(|near| {
            rack.surface_grid.near_box(centre, half, GRID_SLACK, near);
            crate::scene::solid::wrapping_from(first, n).find(|&c| {
                if near[c / 64] >> (c % 64) & 1 == 0 {
                    return false;
                }
                let chunk = &rack.surface[c];
                match turned.as_deref_mut() {
                    None => {
                        mug.may_be_deeper(to_mug.transform_point(chunk.centre), chunk.radius, tol)
                            && chunk
                                .points
                                .iter()
                                .any(|s| mug.deeper_than_local(to_mug.transform_point(*s), tol))
                    }
                    // `rotation * s + translation`, the rotation's part kept.
                    Some(t) => {
                        mug.may_be_deeper(t.centre(c) + shift, chunk.radius, tol)
                            && t.points(c).iter().any(|&q| mug.deeper_than_local(q + shift, tol))
                    }
                }
            })
        })
    }
}

/// How much wider than the completed model's box (m) the chunks its
/// overlap test visits reach: the box is taken to the rack frame and the
/// samples to the model's, each rounded in f32 (≲ 10⁻⁶ m).
const GRID_SLACK: Real = 1e-4;

/// One corrected, scored candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scored {
    /// Index of the candidate in the sampler's output.
    pub index: usize,
    /// Corrected goal pose (mug frame in the rack frame).
    pub pose: Pose,
    pub overlap: bool,
    /// Correction iterations used (0 when the prediction was already free).
    pub iterations: usize,
    pub c_gdc: Real,
    /// Whether it threads a hook through the model's handle
    /// ([`MugModel::threaded`]; `None` when the model cannot tell).
    pub threaded: Option<bool>,
}

/// C_GDC of the mug at `p` (rack frame): the largest fraction of the rack's
/// volume the mug covers when lowered by z ∈ [0, z_max] along `down` (world −z
/// expressed in the rack frame).
pub fn c_gdc(model: &MugModel, p: &Pose, rack: &Rack, down: Vec3, params: &GdcParams) -> Real {
    let steps = (params.z_max / params.z_step).floor() as usize + 1;
    let mut hits = vec![0usize; steps];
    let (lo, hi) = rack.solid.bounds();
    for q in model.samples() {
        let w = p.transform_point(*q);
        // Skip samples that cannot reach the rack's box during the drop.
        let end = w + down * params.z_max;
        if w.max(end).cmplt(lo).any() || w.min(end).cmpgt(hi).any() {
            continue;
        }
        // A drop straight down the rack's z: one column of the grid.
        if rack
            .voxels
            .add_vertical_drop_hits(w, down, params.z_step, &mut hits)
        {
            continue;
        }
        // Most samples drop through an empty column of the rack grid: one
        // test instead of one per height (exact, see `segment_may_hit`).
        if !rack
            .voxels
            .segment_may_hit(w, down, (steps - 1) as Real * params.z_step)
        {
            continue;
        }
        for (k, h) in hits.iter_mut().enumerate() {
            if rack.voxels.occupied_at(w + down * (k as Real * params.z_step)) {
                *h += 1;
            }
        }
    }
    let best = hits.into_iter().max().unwrap_or(0) as Real;
    best * model.sample_volume() / rack.voxels.volume()
}

/// The RNG of candidate `index` of a request.
fn candidate_rng(seed: u64, index: usize) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(0x6dc0_0000 + index as u64);
    r
}

/// Why a GDC correction stopped without an answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GdcError {
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    /// The request's deadline passed between two iterations.
    #[error("deadline passed during the GDC correction")]
    DeadlineExceeded,
}

/// Correct one candidate (rack frame). `deadline` is checked before every
/// iteration (every chunk of proposals with one proposal per iteration), so a
/// request past it stops costing CPU.
pub fn correct(
    model: &MugModel,
    predicted: &Pose,
    rack: &Rack,
    params: &GdcParams,
    renoise: &TranslationRenoise,
    rng: &mut ChaCha8Rng,
    deadline: Option<Instant>,
) -> Result<(Pose, bool, usize), GdcError> {
    // Every proposal keeps the prediction's rotation: the rack samples it
    // turns into the mug's frame serve them all.
    let mut turned = RotatedRack::new(rack);
    let Some(hint) = model.proposal_overlap_witness(predicted, rack, params.tolerance, 0, &mut turned) else {
        return Ok((*predicted, false, 0));
    };
    // A prediction whose hook passes the completed handle near its opening
    // is first moved, in the handle's plane, to put the hook where the
    // opening has the most room (see [`centred`]): one deterministic
    // proposal, tested as fitted with and then without the model's margin.
    if let Some(found) = centred(model, predicted, rack, params, hint) {
        return Ok(found);
    }
    // A prediction the model sees threaded keeps its hook through the handle:
    // a free proposal that leaves it is a fallback, not an answer (see
    // [`Correction`]).
    let keep_threaded = model.threaded(predicted, rack) == Some(true);
    let threaded_enough = |q: &Pose| !keep_threaded || model.threaded(q, rack) == Some(true);
    // Where no proposal is free and threaded, the completed model's growth
    // (its margin for sensor noise) may be what closes the opening: a second
    // pass asks the model as fitted, without it.
    let relax = match model {
        MugModel::Completed { mug, .. } if keep_threaded => Some(mug.margin()),
        _ => None,
    };
    if params.proposals <= 1 {
        return correct_single(
            model,
            predicted,
            hint,
            rack,
            params,
            renoise,
            rng,
            deadline,
            &mut turned,
            &threaded_enough,
            relax,
        );
    }
    let mut current = *predicted;
    let mut fallback = None;
    for it in 1..=params.max_iters {
        if deadline.is_some_and(|d| Instant::now() >= d) {
            return Err(GdcError::DeadlineExceeded);
        }
        let mut best: Option<(Real, Pose)> = None;
        for _ in 0..params.proposals {
            let q = renoise.renoise_pose(predicted, params.t_c, rng)?;
            let d = model.penetration(&q, rack);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, q));
            }
        }
        current = best.expect("at least one proposal").1;
        if model
            .overlap_witness(&current, rack, params.tolerance, hint)
            .is_none()
        {
            if threaded_enough(&current) {
                return Ok((current, false, it));
            }
            fallback.get_or_insert((current, it));
        }
    }
    Ok(match fallback {
        Some((p, it)) => (p, false, it),
        None => (current, true, params.max_iters),
    })
}

/// How far from the completed handle's opening (m) a prediction's hook may
/// cross the handle's plane and still be taken as aimed through it
/// ([`centred`]): a hook that meets the tube counts, one through the body or
/// beyond the handle does not.
const CENTRING_REACH: Real = 0.006;

/// How far along its hook (m, toward the tip when positive) [`centred`]
/// slides a threaded prediction before centring it, in the order tried.
/// The network often threads the handle near the hook's root with the body
/// against the post or the wall board, centimetres deep: re-noising's
/// millimetres cannot free it, sliding along the rod can and keeps it threaded.
const SLIDES_MM: [i32; 21] = [
    0, 3, -3, 6, -6, 9, -9, 12, -12, 15, 18, 21, 24, 27, 30, 33, 36, 39, 42, 45, 48,
];

/// A threaded placement for the prediction `p` (mug frame in the rack
/// frame) whose hook crosses the completed handle's plane within
/// [`CENTRING_REACH`] of its opening: `p` slid along that hook
/// ([`SLIDES_MM`]) and moved in the handle's plane so the hook crosses it
/// where the opening has room ([`CompletedMug::centring_shifts`], most room
/// first). The first such pose free of the rack at `tol`, or else at `tol`
/// plus the model's margin (the model as fitted), with the count of poses
/// tested (at most `max_iters`); `None` for a known mug, a model with no closed opening, no hook
/// near it, or no free pose.
///
/// Why: the network aims most samples through the handle (87 % of raw
/// samples thread the true loop on a single view, `lab/examples/failures.rs`),
/// but the completed model's opening is a millimetre or two smaller than
/// the real one, so many touch its tube, and many sit with the body against
/// the rack's mount; re-noising then finds its first free proposal off the
/// hook, or none.
fn centred(
    model: &MugModel,
    p: &Pose,
    rack: &Rack,
    params: &GdcParams,
    hint: usize,
) -> Option<(Pose, bool, usize)> {
    let MugModel::Completed { mug, .. } = model else {
        return None;
    };
    fn line<'a>(h: &'a crate::scene::Hook, p: &'a Pose) -> impl Iterator<Item = Vec3> + 'a {
        h.centreline.iter().map(|&c| p.inverse_transform_point(c))
    }
    let (distance, along, hook) = rack
        .hooks
        .iter()
        .filter_map(|h| mug.crossing_near_opening(line(h, p)).map(|(d, dir)| (d, dir, h)))
        .min_by(|a, b| a.0.total_cmp(&b.0))?;
    if distance > CENTRING_REACH {
        return None;
    }
    // The hook's direction at the crossing, rack frame.
    let along = p.rotation * along;
    let placements: Vec<Pose> = SLIDES_MM
        .iter()
        .flat_map(|&slide| {
            let slid = Pose::from_parts(p.translation + along * (slide as Real * 1e-3), p.rotation);
            mug.centring_shifts(line(hook, &slid), CENTRING_REACH)
                .into_iter()
                .map(move |shift| Pose::from_parts(slid.translation + slid.rotation * shift, slid.rotation))
        })
        .collect();
    let tries = [params.tolerance, params.tolerance + mug.margin()]
        .into_iter()
        .flat_map(|tol| placements.iter().map(move |c| (tol, c)))
        .take(params.max_iters);
    for (tested, (tol, c)) in tries.enumerate() {
        if model.overlap_witness(c, rack, tol, hint).is_none() && model.threaded(c, rack) == Some(true) {
            return Some((*c, false, tested + 1));
        }
    }
    None
}

/// Proposals tested side by side when one proposal per iteration is drawn,
/// once a candidate has stayed stuck for [`SEQUENTIAL_ITERATIONS`].
const PROPOSAL_CHUNK: usize = 8;

/// Iterations tested one by one before the chunks: most overlapping
/// candidates free themselves within a few, and testing a chunk in parallel
/// costs up to a chunk's work for one iteration's answer — worth it only for
/// the stuck tail, when the other candidates are done and a core is idle.
const SEQUENTIAL_ITERATIONS: usize = 16;

/// What one proposal of a correction is.
///
/// GDC (the paper) stops at the first proposal free of the rack. A
/// completed mug's opening is a little smaller than the real one, so near
/// the handle the first free proposal is often one that re-noising moved
/// off the hook: free, and useless. When the model sees the prediction
/// threaded ([`MugModel::threaded`]), the correction stops at the first
/// free proposal still threaded, and answers the first free one only when
/// none of its iterations is (`rank` then puts it after threaded ones).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Correction {
    Overlaps,
    /// Free of the rack, but off the hook the prediction was on.
    FreeOffHook,
    Accepted,
}

/// [`correct`] with one proposal per iteration (the paper's GDC). Every
/// iteration re-noises the prediction, never the previous proposal, so the
/// proposals are drawn up front in the sequential order, tested one by one
/// for the first [`SEQUENTIAL_ITERATIONS`], then in parallel chunks: the first
/// accepted one (in iteration order) wins, exactly the pose and iteration
/// count the one-by-one loop finds. A candidate that stays stuck — the
/// latency tail — then costs a chunk's wall time per `PROPOSAL_CHUNK`
/// iterations instead of one iteration's.
#[allow(clippy::too_many_arguments)]
fn correct_single(
    model: &MugModel,
    predicted: &Pose,
    hint: usize,
    rack: &Rack,
    params: &GdcParams,
    renoise: &TranslationRenoise,
    rng: &mut ChaCha8Rng,
    deadline: Option<Instant>,
    turned: &mut RotatedRack<'_>,
    threaded_enough: &(dyn Fn(&Pose) -> bool + Sync),
    relax: Option<Real>,
) -> Result<(Pose, bool, usize), GdcError> {
    let proposals: Vec<Result<Pose, ScheduleError>> = (0..params.max_iters)
        .map(|_| renoise.renoise_pose(predicted, params.t_c, rng))
        .collect();
    let (accepted, fallback) = scan_proposals(
        model,
        &proposals,
        hint,
        rack,
        params.tolerance,
        deadline,
        turned,
        threaded_enough,
    )?;
    if let Some(i) = accepted {
        return Ok((proposals[i].clone()?, false, i + 1));
    }
    if let Some(margin) = relax.filter(|m| *m > 0.0) {
        let (accepted, _) = scan_proposals(
            model,
            &proposals,
            hint,
            rack,
            params.tolerance + margin,
            deadline,
            turned,
            threaded_enough,
        )?;
        if let Some(i) = accepted {
            return Ok((proposals[i].clone()?, false, params.max_iters + i + 1));
        }
    }
    if let Some(i) = fallback {
        return Ok((proposals[i].clone()?, false, i + 1));
    }
    let last = proposals.last().cloned().transpose()?.unwrap_or(*predicted);
    Ok((last, true, params.max_iters))
}

/// The first proposal accepted at overlap tolerance `tol` (in iteration
/// order), or none, and the first free one off the hook (see
/// [`Correction`]).
#[allow(clippy::too_many_arguments)]
fn scan_proposals(
    model: &MugModel,
    proposals: &[Result<Pose, ScheduleError>],
    mut hint: usize,
    rack: &Rack,
    tol: Real,
    deadline: Option<Instant>,
    turned: &mut RotatedRack<'_>,
    threaded_enough: &(dyn Fn(&Pose) -> bool + Sync),
) -> Result<(Option<usize>, Option<usize>), GdcError> {
    let judge_free = |q: &Pose| {
        if threaded_enough(q) {
            Correction::Accepted
        } else {
            Correction::FreeOffHook
        }
    };
    // Where the proposal before overlapped (one by one), or the last such
    // place (in the parallel chunks): only how soon a test stops depends on it.
    let judge = |q: &Result<Pose, ScheduleError>, hint: usize| match q {
        Ok(q) => match model.overlap_witness(q, rack, tol, hint) {
            Some(_) => Correction::Overlaps,
            None => judge_free(q),
        },
        Err(_) => Correction::Accepted,
    };
    let mut fallback: Option<usize> = None;
    let mut start = 0;
    while start < proposals.len() {
        if deadline.is_some_and(|d| Instant::now() >= d) {
            return Err(GdcError::DeadlineExceeded);
        }
        let width = if start < SEQUENTIAL_ITERATIONS {
            1
        } else {
            PROPOSAL_CHUNK
        };
        let chunk = &proposals[start..(start + width).min(proposals.len())];
        let verdicts: Vec<Correction> = match chunk {
            [one] => vec![match one.as_ref() {
                Ok(q) => match model.proposal_overlap_witness(q, rack, tol, hint, turned) {
                    Some(w) => {
                        hint = w;
                        Correction::Overlaps
                    }
                    None => judge_free(q),
                },
                Err(_) => Correction::Accepted,
            }],
            _ => chunk.par_iter().map(|q| judge(q, hint)).collect(),
        };
        if let Some(i) = verdicts.iter().position(|v| *v == Correction::Accepted) {
            return Ok((Some(start + i), fallback));
        }
        if fallback.is_none() {
            fallback = verdicts
                .iter()
                .position(|v| *v == Correction::FreeOffHook)
                .map(|i| start + i);
        }
        start += chunk.len();
    }
    Ok((None, fallback))
}

/// Correct, score and rank the candidates of one request, in parallel.
/// `down` is world −z in the rack frame; `seed` the request's seed.
pub fn correct_and_rank(
    model: &MugModel,
    candidates: &[Pose],
    rack: &Rack,
    down: Vec3,
    params: &GdcParams,
    seed: u64,
    deadline: Option<Instant>,
) -> Result<Vec<Scored>, GdcError> {
    let renoise = TranslationRenoise::new(params.beta_start)?;
    let mut scored: Vec<Scored> = candidates
        .par_iter()
        .enumerate()
        .map(|(index, p)| {
            let mut rng = candidate_rng(seed, index);
            let (pose, overlap, iterations) = correct(model, p, rack, params, &renoise, &mut rng, deadline)?;
            Ok(Scored {
                index,
                pose,
                overlap,
                iterations,
                c_gdc: c_gdc(model, &pose, rack, down, params),
                threaded: model.threaded(&pose, rack),
            })
        })
        .collect::<Result<_, GdcError>>()?;
    if let MugModel::Completed { mug, .. } = model
        && !mug.handle_seen()
    {
        agreement::settle_on_mode(model, mug, rack, down, params, &mut scored);
    }
    rank_for(model, rack, &mut scored);
    Ok(scored)
}

/// Non-overlapping first, then those the model says thread a hook through
/// the handle ([`MugModel::threaded`]), then C_GDC descending, then original
/// order. C_GDC alone cannot tell a completed mug pushed off its hook from
/// one still on it: the model's opening is a little smaller than the real
/// one, and a view that hides the handle models none (the
/// `completion::opening` docs).
pub fn rank(scored: &mut [Scored]) {
    scored.sort_by(|a, b| ranked_before((a, 0.0), (b, 0.0)));
}

/// The ranking's order of two candidates with their agreement
/// ([`agreement`]; equal for all where it is not asked): free, threaded,
/// agreement, C_GDC descending, original order.
fn ranked_before((a, ga): (&Scored, Real), (b, gb): (&Scored, Real)) -> std::cmp::Ordering {
    a.overlap
        .cmp(&b.overlap)
        .then((a.threaded != Some(true)).cmp(&(b.threaded != Some(true))))
        .then(gb.total_cmp(&ga))
        .then(b.c_gdc.total_cmp(&a.c_gdc))
        .then(a.index.cmp(&b.index))
}

/// [`rank`], except for a completed mug whose cloud hid the handle
/// ([`CompletedMug::handle_seen`] false): there C_GDC rewards the body
/// landing on the hook, so agreement among the candidates on where the hook
/// crosses the handle's plane ([`agreement`]) ranks before it (after the
/// overlap flag and the threading test).
pub fn rank_for(model: &MugModel, rack: &Rack, scored: &mut [Scored]) {
    let MugModel::Completed { mug, .. } = model else {
        return rank(scored);
    };
    if mug.handle_seen() {
        return rank(scored);
    }
    let crossings: Vec<_> = scored
        .iter()
        .map(|s| agreement::crossing(mug, &s.pose, rack))
        .collect();
    let mut keyed: Vec<(Real, Scored)> = agreement::agreement(&crossings)
        .into_iter()
        .zip(scored.iter().copied())
        .collect();
    keyed.sort_by(|(ga, a), (gb, b)| ranked_before((a, *ga), (b, *gb)));
    for (slot, (_, s)) in scored.iter_mut().zip(keyed) {
        *slot = s;
    }
}

/// Score without correction (the `skip GDC` flag): overlap flags and C_GDC only.
pub fn score_only(
    model: &MugModel,
    candidates: &[Pose],
    rack: &Rack,
    down: Vec3,
    params: &GdcParams,
) -> Vec<Scored> {
    let mut scored: Vec<Scored> = candidates
        .par_iter()
        .enumerate()
        .map(|(index, p)| Scored {
            index,
            pose: *p,
            overlap: model.overlaps(p, rack, params.tolerance),
            iterations: 0,
            c_gdc: c_gdc(model, p, rack, down, params),
            threaded: model.threaded(p, rack),
        })
        .collect();
    rank_for(model, rack, &mut scored);
    scored
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Rot, compose, pose};
    use crate::scene::library::generate_mug;
    use crate::scene::mug::MugSplit;
    use crate::scene::rack::standard_racks;
    use crate::scene::success::hook_through_handle;
    use crate::scene::{HangSide, hang_pose};

    fn fixture() -> (Mug, Rack) {
        (
            generate_mug(2024, MugSplit::Train, 0).unwrap(),
            Rack::generate(&standard_racks()[1]).unwrap(),
        )
    }

    #[test]
    fn a_free_candidate_is_kept_as_is() {
        let (mug, rack) = fixture();
        let model = MugModel::known(&mug);
        let hung = hang_pose(&mug, &rack, 0, HangSide::Left, 0.6).unwrap();
        let out = correct_and_rank(&model, &[hung], &rack, -Vec3::Z, &GdcParams::default(), 1, None).unwrap();
        assert_eq!((out[0].iterations, out[0].overlap), (0, false));
        assert_eq!(out[0].pose, hung);
    }

    #[test]
    fn an_overlapping_candidate_is_moved_free_by_translation_only() {
        let (mug, rack) = fixture();
        let model = MugModel::known(&mug);
        let hung = hang_pose(&mug, &rack, 0, HangSide::Left, 0.6).unwrap();
        // Lower the mug until the handle's inner top sits 2 mm into the rod.
        let lowered = |dz: Real| compose(&pose(Rot::IDENTITY, Vec3::new(0.0, 0.0, -dz)), &hung);
        let touch = (1..40)
            .map(|mm| mm as Real * 0.001)
            .find(|&dz| model.overlaps(&lowered(dz), &rack, 0.0))
            .expect("lowering brings the handle onto the rod");
        let sunk = lowered(touch + 0.002);
        assert!(model.overlaps(&sunk, &rack, 0.0005));
        for proposals in [1, 8] {
            let params = GdcParams {
                proposals,
                ..GdcParams::default()
            };
            let out = correct_and_rank(&model, &[sunk], &rack, -Vec3::Z, &params, 3, None).unwrap();
            let s = out[0];
            assert!(!s.overlap && s.iterations >= 1, "P={proposals}: {s:?}");
            assert_eq!(s.pose.rotation, sunk.rotation, "rotation untouched");
            assert!(!crate::scene::success::overlaps(
                &mug,
                &s.pose,
                &rack,
                &Pose::IDENTITY,
                0.0005
            ));
            assert!(s.pose.translation.distance(sunk.translation) < 0.03);
        }
    }

    #[test]
    fn c_gdc_is_positive_for_a_hung_mug_and_zero_far_away() {
        let (mug, rack) = fixture();
        let model = MugModel::known(&mug);
        let params = GdcParams::default();
        let hung = hang_pose(&mug, &rack, 0, HangSide::Left, 0.6).unwrap();
        let far = compose(&pose(Rot::IDENTITY, Vec3::new(0.5, 0.5, 0.0)), &hung);
        let c = c_gdc(&model, &hung, &rack, -Vec3::Z, &params);
        assert!(
            c > 0.0,
            "dropped onto the rod, the handle covers some rack volume"
        );
        assert_eq!(c_gdc(&model, &far, &rack, -Vec3::Z, &params), 0.0);
        // Independent check: the covered volume can never exceed the mug's volume.
        assert!(c * rack.voxels.volume() <= mug.voxels.volume() * 1.05);
        // It is the largest single-height coverage over the drop: each height
        // scored alone (z_max = 0) at the pose lowered by it.
        let single = GdcParams {
            z_max: 0.0,
            ..params.clone()
        };
        let steps = (params.z_max / params.z_step).floor() as usize;
        let best = (0..=steps)
            .map(|k| {
                let down = Vec3::new(0.0, 0.0, -(k as Real) * params.z_step);
                c_gdc(
                    &model,
                    &compose(&pose(Rot::IDENTITY, down), &hung),
                    &rack,
                    -Vec3::Z,
                    &single,
                )
            })
            .fold(0.0, Real::max);
        // (Within 1 %: a sample moved by the pose instead of along the drop
        // may round into the next voxel.)
        assert!(
            (c - best).abs() <= 0.01 * c,
            "C_GDC {c} vs best single height {best}"
        );
    }

    /// `segment_may_hit` = false must mean no height of the drop is occupied:
    /// 10⁵ random drops around the rack, straight down and slightly tilted.
    #[test]
    fn the_column_test_never_skips_an_occupied_drop() {
        use rand::RngExt;
        let (_, rack) = fixture();
        let g = &rack.voxels;
        let (lo, hi) = rack.solid.bounds();
        let params = GdcParams::default();
        let steps = (params.z_max / params.z_step).floor() as usize + 1;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut skipped, mut hit) = (0, 0);
        for n in 0..100_000 {
            let a = Vec3::new(
                rng.random_range(lo.x - 0.01..hi.x + 0.01),
                rng.random_range(lo.y - 0.01..hi.y + 0.01),
                rng.random_range(lo.z - 0.01..hi.z + 0.06),
            );
            let down = if n % 2 == 0 {
                -Vec3::Z
            } else {
                let t = 0.02;
                Vec3::new(rng.random_range(-t..t), rng.random_range(-t..t), -1.0).normalize()
            };
            let any = (0..steps).any(|k| g.occupied_at(a + down * (k as Real * params.z_step)));
            if !g.segment_may_hit(a, down, (steps - 1) as Real * params.z_step) {
                assert!(!any, "skipped an occupied drop from {a:?} along {down:?}");
                skipped += 1;
            }
            hit += any as usize;
        }
        // Both outcomes occur, so the test exercises the skip and the full loop.
        assert!(skipped > 10_000 && hit > 1_000, "skipped {skipped}, hit {hit}");
    }

    /// The vertical drop's column walk counts the heights that the per-height
    /// lookups count, on 10⁵ drops in and around the rack (down −z, with
    /// signed zeros, and turned about z), and declines a tilted drop.
    #[test]
    fn the_vertical_drop_counts_what_the_lookups_count() {
        use rand::RngExt;
        let (_, rack) = fixture();
        let g = &rack.voxels;
        let (lo, hi) = rack.solid.bounds();
        let params = GdcParams::default();
        let steps = (params.z_max / params.z_step).floor() as usize + 1;
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let turned = Rot::from_rotation_z(0.4).inverse() * -Vec3::Z;
        let mut hit = 0;
        for n in 0..100_000 {
            let a = Vec3::new(
                rng.random_range(lo.x - 0.01..hi.x + 0.01),
                rng.random_range(lo.y - 0.01..hi.y + 0.01),
                rng.random_range(lo.z - 0.01..hi.z + 0.06),
            );
            let down = [-Vec3::Z, Vec3::new(-0.0, 0.0, -1.0), turned][n % 3];
            let want: Vec<usize> = (0..steps)
                .map(|k| g.occupied_at(a + down * (k as Real * params.z_step)) as usize)
                .collect();
            let mut got = vec![0; steps];
            assert!(g.add_vertical_drop_hits(a, down, params.z_step, &mut got));
            assert_eq!(got, want, "drop from {a:?} along {down:?}");
            hit += want.iter().any(|&h| h > 0) as usize;
        }
        assert!(hit > 1_000, "{hit} drops hit the rack");
        let tilted = Vec3::new(0.01, 0.0, -1.0).normalize();
        assert!(!g.add_vertical_drop_hits(lo, tilted, params.z_step, &mut vec![0; steps]));
    }

    #[test]
    fn a_candidate_inside_the_post_is_moved_out() {
        let (mug, rack) = fixture();
        let model = MugModel::known(&mug);
        // Threaded 2 mm from the post surface: the body is a few mm inside the post.
        let s = 0.002 / rack.hooks[0].length();
        let mut into = hang_pose(&mug, &rack, 0, HangSide::Left, s).unwrap();
        // Keep it only a few millimetres deep, so the paper's σ ≈ 5.5 mm search can free it.
        for _ in 0..40 {
            if crate::scene::success::overlaps(&mug, &into, &rack, &Pose::IDENTITY, 0.004) {
                into = compose(&pose(Rot::IDENTITY, rack.hooks[0].point_at(0.5).1 * 0.001), &into);
            }
        }
        assert!(model.overlaps(&into, &rack, 0.0005), "starts in the post");
        let out = correct_and_rank(&model, &[into], &rack, -Vec3::Z, &GdcParams::default(), 8, None).unwrap();
        // Freed by correction (it started overlapping), before the iteration cap.
        let cap = GdcParams::default().max_iters;
        assert!(
            !out[0].overlap && out[0].iterations >= 1 && out[0].iterations < cap,
            "{:?}",
            out[0]
        );
        assert!(!crate::scene::success::overlaps(
            &mug,
            &out[0].pose,
            &rack,
            &Pose::IDENTITY,
            0.0005
        ));
    }

    #[test]
    fn hung_scores_above_floating_beside_or_under_the_rod() {
        let (mug, rack) = fixture();
        let model = MugModel::known(&mug);
        let params = GdcParams::default();
        let hung = hang_pose(&mug, &rack, 0, HangSide::Left, 0.6).unwrap();
        let (_, d) = rack.hooks[0].point_at(0.6);
        let side = Vec3::Z.cross(d);
        // Beside the hook (not under it) and lowered so the rod is above the handle.
        let beside = compose(&pose(Rot::IDENTITY, side * 0.08), &hung);
        let below = compose(&pose(Rot::IDENTITY, Vec3::new(0.0, 0.0, -0.07)), &hung);
        let c = |p: &Pose| c_gdc(&model, p, &rack, -Vec3::Z, &params);
        assert!(
            c(&hung) > c(&beside),
            "hung {} vs beside {}",
            c(&hung),
            c(&beside)
        );
        assert!(c(&hung) > c(&below), "hung {} vs below {}", c(&hung), c(&below));
        let mut ranked = score_only(&model, &[below, beside, hung], &rack, -Vec3::Z, &params);
        rank(&mut ranked);
        assert_eq!(ranked[0].index, 2, "the hung candidate ranks first: {ranked:?}");
    }

    #[test]
    fn ranking_puts_free_then_high_coverage_first_and_is_thread_independent() {
        let (mug, rack) = fixture();
        let model = MugModel::known(&mug);
        let hung = hang_pose(&mug, &rack, 0, HangSide::Left, 0.6).unwrap();
        let cands: Vec<Pose> = (0..12)
            .map(|i| {
                compose(
                    &pose(Rot::IDENTITY, Vec3::new(0.0, 0.0, 0.002 * i as Real - 0.01)),
                    &hung,
                )
            })
            .collect();
        let params = GdcParams::default();
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| correct_and_rank(&model, &cands, &rack, -Vec3::Z, &params, 5, None).unwrap())
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a, b);
        for w in a.windows(2) {
            assert!(!w[0].overlap || w[1].overlap);
            if w[0].overlap == w[1].overlap {
                assert!(w[0].c_gdc >= w[1].c_gdc);
            }
        }
    }

    #[test]
    fn ranking_puts_free_then_threaded_then_high_coverage_first() {
        let at = |index: usize, overlap: bool, threaded: Option<bool>, c_gdc: Real| Scored {
            index,
            pose: Pose::IDENTITY,
            overlap,
            iterations: 0,
            c_gdc,
            threaded,
        };
        let mut s = vec![
            at(0, false, Some(false), 0.5),
            at(1, false, Some(true), 0.1),
            at(2, true, Some(true), 0.9),
            at(3, false, None, 0.3),
            at(4, true, None, 0.95),
        ];
        rank(&mut s);
        // Free before overlapping; among the free, threaded before the rest
        // (which the model cannot tell apart from off the hook), then C_GDC.
        assert_eq!(s.iter().map(|s| s.index).collect::<Vec<_>>(), [1, 0, 3, 2, 4]);
    }

    #[test]
    fn the_completed_model_sees_the_same_overlaps_as_the_mesh() {
        use rand::SeedableRng;
        let (mug, rack) = fixture();
        let cloud = mug.sample_cloud(1500, &mut ChaCha8Rng::seed_from_u64(4));
        let shell = MugModel::completed(&cloud, 0.001).unwrap();
        let hung = hang_pose(&mug, &rack, 0, HangSide::Left, 0.6).unwrap();
        assert!(
            !shell.overlaps(&hung, &rack, 0.0005),
            "hung through the opening is free"
        );
        // Lifted by the free play (clearance less the 5 mm rod) plus 4 mm: the rod
        // sinks into the handle's wall side whatever the fixture mug's opening.
        let play = mug.meta.handle_opening.unwrap().clearance - 0.005;
        let sunk = compose(&pose(Rot::IDENTITY, Vec3::new(0.0, 0.0, play + 0.004)), &hung);
        assert!(shell.overlaps(&sunk, &rack, 0.0005));
        assert!(shell.penetration(&sunk, &rack) > 0.0005);
        let out = correct_and_rank(&shell, &[sunk], &rack, -Vec3::Z, &GdcParams::default(), 2, None).unwrap();
        assert!(!out[0].overlap, "{:?}", out[0]);
        assert!(c_gdc(&shell, &hung, &rack, -Vec3::Z, &GdcParams::default()) > 0.0);
    }

    /// Skipping chunks by [`CompletedMug::may_be_deeper`] returns bit for bit
    /// what testing every chunk in the mug's box returns (the loop before the
    /// skip existed), on 10⁴ poses around the hooks — hung, shifted, tilted and
    /// random — for a whole-surface and a one-view model; and the overlap
    /// test, started at a random chunk, answers as the early-stopping loop
    /// of old does.
    #[test]
    fn skipping_chunks_leaves_the_completed_depth_unchanged() {
        use rand::RngExt;
        let (mug, rack) = fixture();
        let reference = |m: &CompletedMug, p: &Pose, stop: Real| -> Real {
            let (lo, hi) = m.local_bounds();
            let to_mug = compose(&m.to_local(), &p.inverse());
            let mut deepest: Real = 0.0;
            for chunk in &rack.surface {
                let c = to_mug.transform_point(chunk.centre);
                let r = Vec3::splat(chunk.radius);
                if c.cmplt(lo - r).any() || c.cmpgt(hi + r).any() {
                    continue;
                }
                for s in &chunk.points {
                    let d = m.depth_local(to_mug.transform_point(*s));
                    if d > deepest {
                        deepest = d;
                        if deepest > stop {
                            return deepest;
                        }
                    }
                }
            }
            deepest
        };
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let whole = mug.sample_cloud(1500, &mut rng);
        let eye = crate::scene::sensor::random_eye(mug.rays.centre(), (0.4, 1.0), &mut rng);
        let view = mug.rays.view_points(eye, 1024, &mut rng).unwrap();
        let hung: Vec<Pose> = (0..rack.hooks.len())
            .flat_map(|h| {
                [HangSide::Left, HangSide::Right].map(|side| hang_pose(&mug, &rack, h, side, 0.6).unwrap())
            })
            .collect();
        let (mut overlapping, mut free) = (0, 0);
        for cloud in [&whole, &view] {
            let m = CompletedMug::from_cloud(cloud, 0.001).unwrap();
            for n in 0..5_000 {
                let base = hung[n % hung.len()];
                let t = Vec3::new(
                    rng.random_range(-0.03..0.03),
                    rng.random_range(-0.03..0.03),
                    rng.random_range(-0.03..0.03),
                );
                let tilt = match n % 5 {
                    0 => Rot::IDENTITY,
                    4 => crate::geometry::random_rotation(&mut rng),
                    _ => Rot::from_scaled_axis(
                        Vec3::new(
                            rng.random_range(-1.0..1.0),
                            rng.random_range(-1.0..1.0),
                            rng.random_range(-1.0..1.0),
                        ) * 0.3,
                    ),
                };
                let p = compose(
                    &pose(Rot::IDENTITY, t),
                    &pose(base.rotation * tilt, base.translation),
                );
                let stop = if n % 2 == 0 { 0.0005 } else { Real::INFINITY };
                let want = reference(&m, &p, stop);
                let full = reference(&m, &p, Real::INFINITY);
                let got = MugModel::completed_depth(&m, &p, &rack);
                assert_eq!(got.to_bits(), full.to_bits(), "pose {n}: {got} vs {full}");
                if stop < Real::INFINITY {
                    // The overlap test, started at any chunk, answers as the depth does.
                    let first = rng.random_range(0..rack.surface.len());
                    let witness = MugModel::completed_overlap(&m, &p, &rack, stop, first, None);
                    assert_eq!(witness.is_some(), want > stop, "pose {n} from chunk {first}");
                }
                if want > 0.0005 {
                    overlapping += 1;
                } else {
                    free += 1;
                }
            }
        }
        assert!(
            overlapping > 1_000 && free > 1_000,
            "overlapping {overlapping}, free {free}"
        );
    }

    /// The chunk grid never leaves out a chunk with a sample in the box it
    /// is asked about (boxes of every size about the rack, turned and not),
    /// and it does leave chunks out: the overlap test's skips are safe and
    /// they happen.
    #[test]
    fn the_chunk_grid_marks_every_chunk_with_a_sample_in_the_box() {
        use rand::RngExt;
        let (_, rack) = fixture();
        let (lo, hi) = rack.solid.bounds();
        let mut rng = ChaCha8Rng::seed_from_u64(41);
        let mut bits = Vec::new();
        let (mut inside, mut left_out) = (0, 0);
        for n in 0..600 {
            let centre = lo + (hi - lo) * Vec3::new(rng.random(), rng.random(), rng.random());
            let half = Vec3::new(rng.random(), rng.random(), rng.random()) * [0.01, 0.05, 0.12][n % 3];
            rack.surface_grid.near_box(centre, half, 0.0, &mut bits);
            for (c, chunk) in rack.surface.iter().enumerate() {
                let marked = bits[c / 64] >> (c % 64) & 1 == 1;
                let has_sample_in = chunk.points.iter().any(|p| (*p - centre).abs().cmple(half).all());
                assert!(
                    marked || !has_sample_in,
                    "box {n}: chunk {c} has a sample inside but is not marked"
                );
                inside += usize::from(has_sample_in);
                left_out += usize::from(!marked);
            }
        }
        assert!(
            inside > 1_000 && left_out > 100_000,
            "{inside} chunks in boxes, {left_out} left out"
        );
        // A box with no place (a NaN pose) rules nothing out.
        rack.surface_grid.near_box(Vec3::NAN, Vec3::ONE, 0.0, &mut bits);
        assert!((0..rack.surface.len()).all(|c| bits[c / 64] >> (c % 64) & 1 == 1));
    }

    /// The known solid's overlap test, started at any part pair, answers as
    /// the full penetration depth does, and names a pair that overlaps.
    #[test]
    fn the_known_overlap_test_answers_alike_from_any_pair() {
        use rand::RngExt;
        let (mug, rack) = fixture();
        let model = MugModel::known(&mug);
        let hung = hang_pose(&mug, &rack, 0, HangSide::Left, 0.6).unwrap();
        let pairs = mug.solid.parts.len() * rack.solid.parts.len();
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        let (mut overlapping, mut free) = (0, 0);
        for n in 0..4_000 {
            let t = Vec3::new(
                rng.random_range(-0.02..0.02),
                rng.random_range(-0.02..0.02),
                rng.random_range(-0.02..0.02),
            );
            let p = compose(&pose(Rot::from_scaled_axis(t * 10.0), t), &hung);
            let tol = 0.0005;
            let want = model.penetration(&p, &rack) > tol;
            let first = rng.random_range(0..pairs);
            let got = model.overlap_witness(&p, &rack, tol, first);
            assert_eq!(got.is_some(), want, "pose {n} from pair {first}");
            if let Some(f) = got {
                let nb = rack.solid.parts.len();
                let depth = crate::scene::solid::sat_depth(
                    &mug.solid.parts[f / nb],
                    &p,
                    &rack.solid.parts[f % nb],
                    &Pose::IDENTITY,
                );
                assert!(depth > tol, "pose {n}: the named pair is {depth} deep");
                overlapping += 1;
            } else {
                free += 1;
            }
        }
        assert!(
            overlapping > 500 && free > 500,
            "overlapping {overlapping}, free {free}"
        );
    }

    /// The overlap test over samples turned once per rotation finds what the
    /// test that turns every sample anew finds — the same witness chunk, so
    /// the same answer — over candidates turned every way, their proposals
    /// tested in turn through one `RotatedRack` (each new rotation drops what
    /// the last one turned), and with a rack it was not made for.
    #[test]
    fn samples_turned_once_answer_as_samples_turned_anew() {
        use rand::RngExt;
        let (mug, rack) = fixture();
        let other = Rack::generate(&standard_racks()[0]).unwrap();
        let cloud = mug.sample_cloud(1500, &mut ChaCha8Rng::seed_from_u64(6));
        let model = MugModel::completed(&cloud, 0.001).unwrap();
        let hung = hang_pose(&mug, &rack, 0, HangSide::Left, 0.6).unwrap();
        let renoise = TranslationRenoise::new(TranslationRenoise::DEFAULT_BETA_START).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(19);
        let mut turned = RotatedRack::new(&rack);
        let (mut overlapping, mut free) = (0, 0);
        for n in 0..200 {
            let tilt = match n % 4 {
                0 => Rot::IDENTITY,
                3 => crate::geometry::random_rotation(&mut rng),
                _ => Rot::from_scaled_axis(Vec3::new(rng.random(), rng.random(), rng.random()) * 0.4),
            };
            let shift = Vec3::new(
                rng.random_range(-0.01..0.01),
                rng.random_range(-0.01..0.01),
                rng.random_range(-0.01..0.03),
            );
            let candidate = pose(hung.rotation * tilt, hung.translation + shift);
            let mut hint = 0;
            for _ in 0..12 {
                let q = renoise.renoise_pose(&candidate, 1, &mut rng).unwrap();
                let want = model.overlap_witness(&q, &rack, 0.0005, hint);
                let got = model.proposal_overlap_witness(&q, &rack, 0.0005, hint, &mut turned);
                assert_eq!(got, want, "candidate {n}");
                let elsewhere = model.proposal_overlap_witness(&q, &other, 0.0005, hint, &mut turned);
                assert_eq!(elsewhere, model.overlap_witness(&q, &other, 0.0005, hint));
                match want {
                    Some(w) => {
                        hint = w;
                        overlapping += 1;
                    }
                    None => free += 1,
                }
            }
        }
        assert!(
            overlapping > 300 && free > 300,
            "{overlapping} overlapping, {free} free"
        );
    }

    /// A threaded unknown mug slid down its hook until its body meets the
    /// post, or moved in its handle's plane until the rod sinks into the
    /// tube: the correction puts it back on the hook, free of the rack and
    /// threaded as the exact mesh (not the completed model) judges it.
    #[test]
    fn a_threaded_unknown_mug_against_the_post_or_the_tube_is_slid_and_centred_free() {
        let (mug, rack) = fixture();
        let cloud = mug.sample_cloud(2000, &mut ChaCha8Rng::seed_from_u64(5));
        let model = MugModel::completed(&cloud, 0.001).unwrap();
        let exact = MugModel::known(&mug);
        let params = GdcParams::default();
        let renoise = TranslationRenoise::new(params.beta_start).unwrap();
        let hung = hang_pose(&mug, &rack, 0, HangSide::Left, 0.6).unwrap();
        let line = &rack.hooks[0].centreline;
        let along = (line[line.len() - 1] - line[0]).normalize();
        let threads = |p: &Pose| hook_through_handle(&mug, p, &rack, 0, &Pose::IDENTITY);
        let mut moved: Vec<(&str, Pose)> = Vec::new();
        for k in 1..=16 {
            let toward_post = -along * (k as Real * 0.004);
            moved.push((
                "toward the post",
                pose(hung.rotation, hung.translation + toward_post),
            ));
        }
        for k in -8..=8 {
            // Up or down the handle's plane (the mug frame's x-z plane).
            let in_plane = hung.rotation * Vec3::new(0.0, 0.0, k as Real * 0.002);
            moved.push((
                "in the handle's plane",
                pose(hung.rotation, hung.translation + in_plane),
            ));
        }
        let mut cases = [0, 0];
        for (n, (how, p)) in moved.iter().enumerate() {
            if !exact.overlaps(p, &rack, params.tolerance) || !threads(p) {
                continue;
            }
            cases[(*how == "toward the post") as usize] += 1;
            let (q, overlap, _) = correct(
                &model,
                p,
                &rack,
                &params,
                &renoise,
                &mut candidate_rng(n as u64, 0),
                None,
            )
            .unwrap();
            assert!(!overlap, "{how} ({n}): the model still overlaps");
            assert!(
                !exact.overlaps(&q, &rack, params.tolerance),
                "{how} ({n}): the exact mesh overlaps by {} m",
                exact.penetration(&q, &rack)
            );
            assert!(threads(&q), "{how} ({n}): off the hook");
        }
        assert!(
            cases[0] >= 2 && cases[1] >= 2,
            "{cases:?} overlapping and threaded"
        );
    }

    /// The fixture's mug completed from its back half only (x < 0 of its
    /// frame): no point of the handle.
    fn seen_from_behind(mug: &Mug) -> MugModel {
        let cloud: Vec<Vec3> = mug
            .sample_cloud(3000, &mut ChaCha8Rng::seed_from_u64(6))
            .into_iter()
            .filter(|p| p.x < 0.0)
            .collect();
        MugModel::completed(&cloud, 0.001).unwrap()
    }

    /// A view from behind hides the handle: the completed model is the body
    /// alone, and C_GDC prefers the poses whose body sits over the hook. The
    /// candidates that agree on where the hook crosses the handle's plane —
    /// here the hung ones, on both sides — rank first instead.
    #[test]
    fn a_hidden_handle_ranks_the_agreeing_candidates_before_c_gdc() {
        let (mug, rack) = fixture();
        let model = seen_from_behind(&mug);
        let MugModel::Completed { mug: completed, .. } = &model else {
            unreachable!()
        };
        assert!(!completed.handle_seen());
        let params = GdcParams::default();
        let threads = |p: &Pose| hook_through_handle(&mug, p, &rack, 0, &Pose::IDENTITY);
        let mut candidates = Vec::new();
        for (k, side) in [HangSide::Left, HangSide::Right, HangSide::Left]
            .into_iter()
            .enumerate()
        {
            let hung = hang_pose(&mug, &rack, 0, side, 0.55 + 0.05 * k as Real).unwrap();
            candidates.push(hung);
        }
        // The body over the hook, and the hook through the mug's air beside it.
        let hung = candidates[0];
        for lift in [0.03, 0.05] {
            let body = hung.rotation * Vec3::new(-0.05, 0.0, lift);
            candidates.insert(0, pose(hung.rotation, hung.translation + body));
        }
        let free: Vec<bool> = candidates
            .iter()
            .map(|p| !model.overlaps(p, &rack, params.tolerance))
            .collect();
        assert!(free.iter().all(|&f| f), "{free:?}");
        assert!(candidates.iter().filter(|p| threads(p)).count() == 3);
        let mut by_c_gdc = score_only(&model, &candidates, &rack, -Vec3::Z, &params);
        rank(&mut by_c_gdc);
        assert!(
            !threads(&by_c_gdc[0].pose),
            "C_GDC alone should prefer the body over the hook"
        );
        let ranked = score_only(&model, &candidates, &rack, -Vec3::Z, &params);
        assert!(
            ranked[..3].iter().all(|s| threads(&s.pose)),
            "{:?}",
            ranked.iter().map(|s| s.index).collect::<Vec<_>>()
        );
        // Deterministic: the same candidates give the same order.
        let again = score_only(&model, &candidates, &rack, -Vec3::Z, &params);
        assert_eq!(ranked, again);
    }

    /// A hidden handle's candidates resting with the rod on the top of the
    /// opening (where the demonstrations hang a mug) sink the rod into the
    /// true tube; GDC, which sees only the body, calls them free. Settling on
    /// the crossings' mode and lifting the mug puts the rod back in the
    /// opening: judged by the exact mesh, the top answer is free and threaded.
    #[test]
    fn a_hidden_handle_resting_on_the_rod_is_lifted_into_the_opening() {
        let (mug, rack) = fixture();
        let model = seen_from_behind(&mug);
        let exact = MugModel::known(&mug);
        let params = GdcParams::default();
        let clearance = mug.meta.handle_opening.unwrap().clearance;
        let threads = |p: &Pose| hook_through_handle(&mug, p, &rack, 0, &Pose::IDENTITY);
        let resting: Vec<Pose> = [
            (HangSide::Left, 0.0),
            (HangSide::Right, 0.001),
            (HangSide::Left, -0.001),
        ]
        .into_iter()
        .enumerate()
        .map(|(k, (side, jitter))| {
            let hung = hang_pose(&mug, &rack, 0, side, 0.45 + 0.05 * k as Real).unwrap();
            pose(hung.rotation, hung.translation - Vec3::Z * (clearance + jitter))
        })
        .collect();
        for p in &resting {
            assert!(threads(p) && exact.overlaps(p, &rack, params.tolerance));
            assert!(!model.overlaps(p, &rack, params.tolerance));
        }
        let out = correct_and_rank(&model, &resting, &rack, -Vec3::Z, &params, 3, None).unwrap();
        let top = out[0].pose;
        assert!(!out[0].overlap);
        assert!(threads(&top), "off the hook");
        assert!(
            !exact.overlaps(&top, &rack, params.tolerance),
            "the exact mesh still overlaps by {} m",
            exact.penetration(&top, &rack)
        );
    }

    /// The chunked parallel search returns what the one-by-one loop returns
    /// — the paper's, with a threaded prediction kept threaded (first the
    /// free proposal still threaded, then one free of the model as fitted,
    /// then the first free one): the same pose bits, the same iteration
    /// count, the same stuck flag — on overlapping candidates of both mug
    /// models, with the model's own threading test and with a stand-in that
    /// calls half the proposals off the hook (the fixture's opening is wide:
    /// its free proposals stay threaded, so only the stand-in reaches the
    /// fallback and the relaxed pass).
    #[test]
    fn chunked_proposals_reproduce_the_sequential_loop() {
        use rand::RngExt;
        let (mug, rack) = fixture();
        let cloud = mug.sample_cloud(1500, &mut ChaCha8Rng::seed_from_u64(4));
        let hung = hang_pose(&mug, &rack, 0, HangSide::Left, 0.6).unwrap();
        let params = GdcParams {
            max_iters: 30,
            ..GdcParams::default()
        };
        let renoise = TranslationRenoise::new(params.beta_start).unwrap();
        let (tol, max) = (params.tolerance, params.max_iters);
        let sequential = |model: &MugModel,
                          p: &Pose,
                          on_hook: &dyn Fn(&Pose) -> bool,
                          relax: Option<Real>,
                          rng: &mut ChaCha8Rng|
         -> (Pose, bool, usize) {
            let proposals: Vec<Pose> = (0..max)
                .map(|_| renoise.renoise_pose(p, params.t_c, rng).unwrap())
                .collect();
            let free = |q: &Pose, tol: Real| !model.overlaps(q, &rack, tol);
            if let Some(i) = proposals.iter().position(|q| free(q, tol) && on_hook(q)) {
                return (proposals[i], false, i + 1);
            }
            if let Some(m) = relax
                && let Some(i) = proposals.iter().position(|q| free(q, tol + m) && on_hook(q))
            {
                return (proposals[i], false, max + i + 1);
            }
            match proposals.iter().position(|q| free(q, tol)) {
                Some(i) => (proposals[i], false, i + 1),
                None => (proposals[max - 1], true, max),
            }
        };
        let bits = |p: &Pose| p.translation.to_array().map(f32::to_bits);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let (mut tested, mut stuck, mut late, mut threaded) = (0, 0, 0, 0);
        let (mut relaxed, mut fell_back, mut centred_n) = (0, 0, 0);
        for model in [MugModel::known(&mug), MugModel::completed(&cloud, 0.001).unwrap()] {
            let margin = match &model {
                MugModel::Completed { mug, .. } => Some(mug.margin()),
                MugModel::Known { .. } => None,
            };
            for n in 0..60u64 {
                let shift = Vec3::new(
                    rng.random_range(-0.004..0.004),
                    rng.random_range(-0.004..0.004),
                    rng.random_range(-0.012..0.03),
                );
                let p = compose(&pose(Rot::IDENTITY, shift), &hung);
                if !model.overlaps(&p, &rack, params.tolerance) {
                    continue;
                }
                // The model's threading test, through `correct`.
                let keep = model.threaded(&p, &rack) == Some(true);
                let on_hook = |q: &Pose| !keep || model.threaded(q, &rack) == Some(true);
                let relax = margin.filter(|_| keep);
                // A threaded placement found by sliding and centring answers
                // first ([`centred`]); else the proposals, one by one.
                let placed = centred(&model, &p, &rack, &params, 0);
                centred_n += placed.is_some() as usize;
                let want = placed
                    .unwrap_or_else(|| sequential(&model, &p, &on_hook, relax, &mut candidate_rng(n, 0)));
                let got = correct(
                    &model,
                    &p,
                    &rack,
                    &params,
                    &renoise,
                    &mut candidate_rng(n, 0),
                    None,
                )
                .unwrap();
                assert_eq!(bits(&got.0), bits(&want.0));
                assert_eq!((got.1, got.2), (want.1, want.2), "shift {shift:?}");
                tested += 1;
                threaded += keep as usize;
                if placed.is_some() {
                    continue;
                }
                stuck += want.1 as usize;
                late += (!want.1 && want.2 > SEQUENTIAL_ITERATIONS) as usize;
                // A stand-in that keeps only proposals left of the prediction.
                let left = |q: &Pose| q.translation.x < p.translation.x;
                let want = sequential(&model, &p, &left, margin, &mut candidate_rng(n, 1));
                let got = correct_single(
                    &model,
                    &p,
                    0,
                    &rack,
                    &params,
                    &renoise,
                    &mut candidate_rng(n, 1),
                    None,
                    &mut RotatedRack::new(&rack),
                    &left,
                    margin,
                )
                .unwrap();
                assert_eq!(bits(&got.0), bits(&want.0));
                assert_eq!((got.1, got.2), (want.1, want.2), "shift {shift:?}, stand-in");
                relaxed += (want.2 > max) as usize;
                fell_back += (!want.1 && want.2 <= max && !left(&want.0)) as usize;
            }
        }
        // Every path ran: some candidates freed within the sequential head,
        // some only in the parallel chunks or never; threaded ones; the
        // relaxed pass and the fallback.
        assert!(
            tested >= 40 && late >= 1 && stuck >= 1 && tested > late + stuck && threaded >= 5,
            "{tested} overlapping, {late} freed in the chunks, {stuck} stuck, {threaded} threaded"
        );
        assert!(
            relaxed >= 1 && fell_back >= 1 && centred_n >= 1,
            "{relaxed} relaxed, {fell_back} fell back, {centred_n} placed by centring"
        );
    }
}
