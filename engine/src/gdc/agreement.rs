//! Ranking the candidates of an unknown mug whose handle the camera did not see.
//!
//! Why not C_GDC: it scores how much of the rack the mug covers when lowered,
//! and a completed mug without a handle is its body alone — which covers the
//! rack most where it would land *on* the hook, not hang from it by the
//! handle. The threading test has no opening to tell by. What is left is the
//! network: its samples for a cloud that hides the handle still put the hook
//! where, from the body, it expects the handle's opening; where several of the
//! K samples agree is that belief, a lone sample elsewhere its noise. So each
//! candidate scores how many of the others cross the handle's plane
//! (y = 0 of the mug frame, `CompletedMug::handle_plane_crossing`) near where
//! it does: a Gaussian kernel of width [`AGREEMENT_SIGMA`] summed over them.
//!
//! The crossing is the same on both hanging sides (a mug turned about its
//! hook keeps the hook in the same place of its handle), so a request whose
//! samples split between the sides still agrees.
//!
//! GDC cannot free the rod from a handle it does not model, so
//! [`settle_on_mode`] also moves each free candidate: its crossing to the
//! mode of all the crossings (mean shift, [`mode`]), and the mug up by
//! [`HIDDEN_HANDLE_LIFT`]. The demonstrations hang the mug at rest, the top of
//! its opening on the rod, and the samples put the rod there or into the
//! tube above; lifting the mug moves the rod down into the opening. The lift
//! was chosen on *training* mugs' views that hide the handle (the
//! `lab/examples/failures.rs` probe, `--split train --hidden-only`; top-1
//! on the paper's racks 36.6 % without the step, 39.0 % with the mode alone,
//! 44.5 / 53.0 / 57.9 / 61.6 / 62.8 / 54.9 % lifted by 2 / 4 / 6 / 8 / 10 /
//! 12 mm; on the rack family 20.5 % without, 37.9 % at 8 mm): the middle of
//! the plateau, not its edge. A candidate the move would make overlap (the
//! body against the rack) keeps its crossing's mode without the lift, or
//! stays where it was.

use crate::completion::CompletedMug;
use crate::geometry::{Pose, Real, Vec3, pose};
use crate::scene::Rack;

use super::{GdcParams, MugModel, Scored, c_gdc};

/// How far a free candidate of a mug whose handle was hidden is lifted
/// along world up (m), after its crossing is moved to the mode.
pub const HIDDEN_HANDLE_LIFT: Real = 0.008;

/// Width of the agreement kernel (m): about a handle opening's half-height.
pub const AGREEMENT_SIGMA: Real = 0.005;

/// Where the rack's hooks cross the mug's handle plane for the mug at `p`
/// (rack frame): of all hooks, the crossing nearest the body's axis.
pub fn crossing(mug: &CompletedMug, p: &Pose, rack: &Rack) -> Option<(Real, Real)> {
    rack.hooks
        .iter()
        .filter_map(|h| mug.handle_plane_crossing(h.centreline.iter().map(|&c| p.inverse_transform_point(c))))
        .min_by(|a, b| a.2.total_cmp(&b.2))
        .map(|(x, z, _)| (x, z))
}

/// Per crossing, the agreement of the others with it: Σ exp(−d²/2σ²) over
/// the other crossings at distance d (0 for a pose whose hooks cross the
/// plane nowhere). Summed in index order: the same inputs give the same bits.
pub fn agreement(crossings: &[Option<(Real, Real)>]) -> Vec<Real> {
    let two_s2 = 2.0 * AGREEMENT_SIGMA * AGREEMENT_SIGMA;
    crossings
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let Some(a) = a else { return 0.0 };
            crossings
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .filter_map(|(_, b)| b.as_ref())
                .map(|b| {
                    let d2 = (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2);
                    (-d2 / two_s2).exp()
                })
                .sum()
        })
        .collect()
}

/// The mode of the crossings nearest `from`: mean shift with the agreement
/// kernel, a fixed number of steps (every crossing weighs in, in index order).
pub fn mode(crossings: &[Option<(Real, Real)>], from: (Real, Real)) -> (Real, Real) {
    let two_s2 = 2.0 * AGREEMENT_SIGMA * AGREEMENT_SIGMA;
    let mut m = from;
    for _ in 0..MODE_STEPS {
        let (mut sx, mut sz, mut sw) = (0.0, 0.0, 0.0);
        for c in crossings.iter().flatten() {
            let w = (-((c.0 - m.0).powi(2) + (c.1 - m.1).powi(2)) / two_s2).exp();
            sx += w * c.0;
            sz += w * c.1;
            sw += w;
        }
        if sw <= 0.0 {
            break;
        }
        m = (sx / sw, sz / sw);
    }
    m
}

/// Mean-shift steps of [`mode`].
const MODE_STEPS: usize = 12;

/// Move each free candidate of a completed mug whose cloud hid the handle so
/// that its hook crosses the handle's plane at the crossings' mode, and lift
/// it by [`HIDDEN_HANDLE_LIFT`] (the module docs say why); a move that makes
/// the model overlap the rack is tried without the lift, then not made.
/// `down` is world −z in the rack frame. The crossings are those before any
/// move, so the result does not depend on the order candidates are moved in.
pub fn settle_on_mode(
    model: &MugModel,
    mug: &CompletedMug,
    rack: &Rack,
    down: Vec3,
    params: &GdcParams,
    scored: &mut [Scored],
) {
    let crossings: Vec<_> = scored.iter().map(|s| crossing(mug, &s.pose, rack)).collect();
    let back = mug.to_local().rotation.inverse();
    for (s, c) in scored.iter_mut().zip(&crossings) {
        let Some(c) = *c else { continue };
        if s.overlap {
            continue;
        }
        let m = mode(&crossings, c);
        // Moving the mug by v (its frame) moves the crossing by −v.
        let shift = s.pose.rotation * (back * Vec3::new(c.0 - m.0, 0.0, c.1 - m.1));
        for lift in [HIDDEN_HANDLE_LIFT, 0.0] {
            let q = pose(s.pose.rotation, s.pose.translation + shift - down * lift);
            if !model.overlaps(&q, rack, params.tolerance) {
                s.pose = q;
                s.c_gdc = c_gdc(model, &q, rack, down, params);
                s.threaded = model.threaded(&q, rack);
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crossings_that_agree_score_highest_and_a_missing_one_scores_nothing() {
        let c = [
            Some((0.06, 0.050)),
            Some((0.061, 0.052)),
            Some((0.059, 0.049)),
            Some((0.030, 0.010)),
            None,
        ];
        let a = agreement(&c);
        assert!(a[..3].iter().all(|&x| x > 1.5), "{a:?}");
        assert!(a[3] < 1e-3, "{a:?}");
        assert_eq!(a[4], 0.0);
    }
}
