//! Noise schedules and their coefficients (DESIGN §4; Ho et al. 2020).
//!
//! Indexing follows the paper: timesteps t = 1..=T, ᾱ_0 = 1. Coefficients are
//! kept in f64 (ᾱ_t products lose digits in f32 long before T = 1000).
//!
//! [`NoiseSchedule::set_timesteps`] picks n ≤ T inference timesteps; a reverse
//! step then goes from τ_i to τ_{i−1} with the *respaced* β = 1 − ᾱ_{τ_i}/ᾱ_{τ_{i−1}}
//! (Nichol & Dhariwal 2021), which reduces to the standard DDPM step when n = T.

pub mod hybrid;

pub use hybrid::{HybridScheduler, Noise, PredictionType, SchedulerConfig};

use serde::{Deserialize, Serialize};

/// How β_t grows with t.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum BetaSchedule {
    /// β linear from `start` to `end` over T steps.
    Linear { start: f64, end: f64 },
    /// ᾱ_t = cos²(((t/T + s)/(1 + s))·π/2) / (same at 0), β clipped at `max_beta`
    /// (Nichol & Dhariwal 2021).
    Cosine { s: f64, max_beta: f64 },
}

impl BetaSchedule {
    /// The linear schedule of DDPM (1e-4 … 0.02 at T = 1000) rescaled to T steps,
    /// so ᾱ_T ends near the same value whatever T.
    pub fn linear_for(t_max: usize) -> BetaSchedule {
        let k = 1000.0 / t_max as f64;
        BetaSchedule::Linear {
            start: (1e-4 * k).min(0.5),
            end: (0.02 * k).min(0.999),
        }
    }

    pub fn cosine() -> BetaSchedule {
        BetaSchedule::Cosine {
            s: 0.008,
            max_beta: 0.999,
        }
    }
}

/// Why a schedule or a step was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScheduleError {
    #[error("T must be ≥ 1, got {0}")]
    ZeroSteps(usize),
    #[error("β_t = {beta} at t = {t} is outside (0, 1); check the schedule's start/end")]
    BadBeta { t: usize, beta: f64 },
    #[error("timestep {t} is outside 1..={t_max}")]
    TimestepOutOfRange { t: usize, t_max: usize },
    #[error("cannot pick {n} inference steps from T = {t_max}; need 1 ≤ n ≤ T")]
    BadInferenceSteps { n: usize, t_max: usize },
}

/// β_t, α_t, ᾱ_t for t = 1..=T.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseSchedule {
    kind: BetaSchedule,
    /// Index 0 is unused padding so that `betas[t]` is β_t.
    betas: Vec<f64>,
    /// `alpha_bars[0] = 1`.
    alpha_bars: Vec<f64>,
}

/// The coefficients of one reverse transition t → prev (prev < t).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub t: usize,
    pub prev: usize,
    pub alpha_bar_t: f64,
    pub alpha_bar_prev: f64,
    /// Respaced β = 1 − ᾱ_t/ᾱ_prev.
    pub beta: f64,
    /// Posterior variance β̃ = β (1 − ᾱ_prev)/(1 − ᾱ_t).
    pub posterior_variance: f64,
    /// Weight of x̂_0 in the posterior mean: √ᾱ_prev β/(1 − ᾱ_t).
    pub coef_x0: f64,
    /// Weight of x_t in the posterior mean: √α (1 − ᾱ_prev)/(1 − ᾱ_t), α = 1 − β.
    pub coef_xt: f64,
}

impl NoiseSchedule {
    pub fn new(kind: BetaSchedule, t_max: usize) -> Result<NoiseSchedule, ScheduleError> {
        if t_max == 0 {
            return Err(ScheduleError::ZeroSteps(0));
        }
        let mut betas = vec![0.0; t_max + 1];
        match kind {
            BetaSchedule::Linear { start, end } => {
                for (t, b) in betas.iter_mut().enumerate().skip(1) {
                    let f = if t_max == 1 {
                        0.0
                    } else {
                        (t - 1) as f64 / (t_max - 1) as f64
                    };
                    *b = start + f * (end - start);
                }
            }
            BetaSchedule::Cosine { s, max_beta } => {
                let abar = |t: f64| {
                    ((t / t_max as f64 + s) / (1.0 + s) * std::f64::consts::FRAC_PI_2)
                        .cos()
                        .powi(2)
                };
                for (t, b) in betas.iter_mut().enumerate().skip(1) {
                    *b = (1.0 - abar(t as f64) / abar((t - 1) as f64)).min(max_beta);
                }
            }
        }
        let mut alpha_bars = vec![1.0; t_max + 1];
        for t in 1..=t_max {
            let b = betas[t];
            if !(b > 0.0 && b < 1.0) {
                return Err(ScheduleError::BadBeta { t, beta: b });
            }
            alpha_bars[t] = alpha_bars[t - 1] * (1.0 - b);
        }
        Ok(NoiseSchedule {
            kind,
            betas,
            alpha_bars,
        })
    }

    pub fn kind(&self) -> BetaSchedule {
        self.kind
    }

    /// T, the number of training timesteps.
    pub fn len(&self) -> usize {
        self.betas.len() - 1
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn check(&self, t: usize) -> Result<(), ScheduleError> {
        if (1..=self.len()).contains(&t) {
            Ok(())
        } else {
            Err(ScheduleError::TimestepOutOfRange { t, t_max: self.len() })
        }
    }

    pub fn beta(&self, t: usize) -> Result<f64, ScheduleError> {
        self.check(t)?;
        Ok(self.betas[t])
    }

    /// ᾱ_t for t ∈ 0..=T (ᾱ_0 = 1).
    pub fn alpha_bar(&self, t: usize) -> Result<f64, ScheduleError> {
        if t == 0 {
            return Ok(1.0);
        }
        self.check(t)?;
        Ok(self.alpha_bars[t])
    }

    /// Coefficients of the reverse transition `t → prev` (any prev < t; prev = t − 1 is DDPM).
    pub fn transition(&self, t: usize, prev: usize) -> Result<Transition, ScheduleError> {
        self.check(t)?;
        if prev >= t {
            return Err(ScheduleError::TimestepOutOfRange {
                t: prev,
                t_max: t - 1,
            });
        }
        let ab_t = self.alpha_bars[t];
        let ab_p = self.alpha_bars[prev];
        let alpha = ab_t / ab_p;
        let beta = 1.0 - alpha;
        Ok(Transition {
            t,
            prev,
            alpha_bar_t: ab_t,
            alpha_bar_prev: ab_p,
            beta,
            posterior_variance: beta * (1.0 - ab_p) / (1.0 - ab_t),
            coef_x0: ab_p.sqrt() * beta / (1.0 - ab_t),
            coef_xt: alpha.sqrt() * (1.0 - ab_p) / (1.0 - ab_t),
        })
    }

    /// `n` inference timesteps, descending from T, evenly spaced ("trailing"
    /// spacing: the first is always T, so sampling starts from the prior).
    pub fn set_timesteps(&self, n: usize) -> Result<Vec<usize>, ScheduleError> {
        let t_max = self.len();
        if n == 0 || n > t_max {
            return Err(ScheduleError::BadInferenceSteps { n, t_max });
        }
        let mut ts: Vec<usize> = (0..n)
            .map(|i| ((t_max as f64 * (n - i) as f64 / n as f64).round() as usize).max(1))
            .collect();
        ts.dedup();
        Ok(ts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_schedule_values() {
        let s = NoiseSchedule::new(
            BetaSchedule::Linear {
                start: 1e-4,
                end: 0.02,
            },
            1000,
        )
        .unwrap();
        assert_eq!(s.beta(1).unwrap(), 1e-4);
        assert!((s.beta(1000).unwrap() - 0.02).abs() < 1e-15);
        // ᾱ_t = Π(1 − β_s), checked by a direct product.
        let direct: f64 = (1..=500).map(|t| 1.0 - s.beta(t).unwrap()).product();
        assert!((s.alpha_bar(500).unwrap() - direct).abs() < 1e-15);
        assert_eq!(s.alpha_bar(0).unwrap(), 1.0);
    }

    #[test]
    fn rescaled_linear_ends_near_zero_for_any_t() {
        for t_max in [20, 50, 100, 1000] {
            let s = NoiseSchedule::new(BetaSchedule::linear_for(t_max), t_max).unwrap();
            let end = s.alpha_bar(t_max).unwrap();
            assert!(end < 1e-3, "T={t_max}: ᾱ_T = {end}");
        }
    }

    #[test]
    fn cosine_schedule_is_monotone_and_ends_at_zero() {
        let s = NoiseSchedule::new(BetaSchedule::cosine(), 50).unwrap();
        for t in 1..50 {
            assert!(s.alpha_bar(t + 1).unwrap() < s.alpha_bar(t).unwrap());
        }
        assert!(s.alpha_bar(50).unwrap() < 1e-6);
    }

    #[test]
    fn posterior_coefficients_match_ddpm_and_limits() {
        let s = NoiseSchedule::new(BetaSchedule::linear_for(50), 50).unwrap();
        for t in 2..=50 {
            let tr = s.transition(t, t - 1).unwrap();
            let b = s.beta(t).unwrap();
            assert!(
                (tr.beta - b).abs() < 1e-12,
                "respacing at prev = t − 1 is the identity"
            );
            let ab_t = s.alpha_bar(t).unwrap();
            let ab_p = s.alpha_bar(t - 1).unwrap();
            assert!((tr.posterior_variance - b * (1.0 - ab_p) / (1.0 - ab_t)).abs() < 1e-15);
            // μ̃ is an interpolation: with x_0 = x_t = 1 and √ᾱ scalings it stays consistent:
            // c0·√ᾱ_t/… — the DDPM identity c0 + ct·√α_t… checked via the mean of a forward sample:
            // E[x_{t-1} | x_0] = √ᾱ_{t-1} x_0 = c0 x_0 + ct E[x_t|x_0] = c0 x_0 + ct √ᾱ_t x_0.
            let lhs = ab_p.sqrt();
            let rhs = tr.coef_x0 + tr.coef_xt * ab_t.sqrt();
            assert!((lhs - rhs).abs() < 1e-12, "t={t}: {lhs} vs {rhs}");
        }
        // At t = 1 the posterior is x_0 exactly: variance 0, all weight on x̂_0.
        let tr = s.transition(1, 0).unwrap();
        assert_eq!(tr.posterior_variance, 0.0);
        assert!((tr.coef_x0 - 1.0).abs() < 1e-12 && tr.coef_xt == 0.0);
    }

    #[test]
    fn set_timesteps_spans_t_to_1() {
        let s = NoiseSchedule::new(BetaSchedule::linear_for(50), 50).unwrap();
        assert_eq!(s.set_timesteps(50).unwrap(), (1..=50).rev().collect::<Vec<_>>());
        let ts = s.set_timesteps(10).unwrap();
        assert_eq!(ts, vec![50, 45, 40, 35, 30, 25, 20, 15, 10, 5]);
        assert_eq!(s.set_timesteps(1).unwrap(), vec![50]);
        assert!(s.set_timesteps(0).is_err() && s.set_timesteps(51).is_err());
    }

    #[test]
    fn bad_input_is_typed() {
        assert_eq!(
            NoiseSchedule::new(BetaSchedule::linear_for(10), 0).unwrap_err(),
            ScheduleError::ZeroSteps(0)
        );
        assert!(matches!(
            NoiseSchedule::new(BetaSchedule::Linear { start: 0.0, end: 0.1 }, 10),
            Err(ScheduleError::BadBeta { t: 1, .. })
        ));
        let s = NoiseSchedule::new(BetaSchedule::linear_for(10), 10).unwrap();
        assert!(matches!(
            s.beta(0),
            Err(ScheduleError::TimestepOutOfRange { t: 0, .. })
        ));
        assert!(s.beta(11).is_err() && s.transition(3, 3).is_err());
    }
}
