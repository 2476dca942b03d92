//! The hybrid SE(3) scheduler: DDPM on the translation, IGSO(3) diffusion on the
//! rotation (paper eqs. 13–14, DESIGN §4). Model-free, diffusers style: it holds
//! no network; `add_noise` makes training pairs, `step` takes a model output.
//!
//! Forward (t ∈ 1..=T):
//!   x_t = √ᾱ_t x_0 + √(1−ᾱ_t) ε,           ε ~ N(0, I)
//!   R_t = λ(√ᾱ_t, R_0) · E,                 E ~ IGSO(3)(I, 1−ᾱ_t),  ε_R = log E
//! Reverse (t → prev):
//!   x̂_0 = (x_t − √(1−ᾱ_t) ε̂)/√ᾱ_t,        R̂_0 = λ(1/√ᾱ_t, R_t · exp(−ε̂_R))
//!   μ̃_x = c₀ x̂_0 + c_t x_t,                μ̃_R = λ(c₀, R̂_0) · λ(c_t, R_t)
//!   x_prev = μ̃_x + √β̃ z,                    R_prev = μ̃_R · IGSO(3)(I, β̃)
//! with c₀ = √ᾱ_prev β/(1−ᾱ_t) and c_t = √α (1−ᾱ_prev)/(1−ᾱ_t). The paper
//! prints √α_{t−1} in c_t; the DDPM posterior has √α_t, used here (the
//! consistency identity is tested in `schedule`).
//!
//! At large t, 1/√ᾱ_t is large and the scaled angle of R̂_0 passes π; `exp`
//! then wraps it onto SO(3). [`PredictionType::Sample`] (the network predicts
//! x̂_0 and log R̂_0 directly) avoids the wrap; which samples better is a
//! property of the trained network, measured where it is trained.

use std::sync::OnceLock;

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::geometry::{Pose, Real, Rot, Vec3, lambda, pose, so3_exp, so3_log};
use crate::igso3::{Igso3, Igso3Error};
use crate::schedule::{BetaSchedule, NoiseSchedule, ScheduleError, Transition};

/// The 2×3 noise of one pose: `[ε_t (translation), ε_R (rotation vector)]`.
pub type Noise = [Vec3; 2];

/// What the network's 2×3 output means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PredictionType {
    /// The noise (ε_t, ε_R) — the paper's parameterisation.
    #[default]
    Epsilon,
    /// The clean pose itself (x̂_0, log R̂_0).
    Sample,
}

/// Everything that defines a scheduler (saved beside the weights).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SchedulerConfig {
    pub beta: BetaSchedule,
    /// T, the training timesteps.
    pub train_steps: usize,
    /// Reverse steps at inference (≤ T).
    pub inference_steps: usize,
    #[serde(default)]
    pub prediction: PredictionType,
}

impl SchedulerConfig {
    /// T = 50 with the rescaled linear schedule, all 50 steps at inference.
    pub fn default_for(train_steps: usize) -> SchedulerConfig {
        SchedulerConfig {
            beta: BetaSchedule::linear_for(train_steps),
            train_steps,
            inference_steps: train_steps,
            prediction: PredictionType::Epsilon,
        }
    }
}

/// Why a diffusion call was refused. Nothing NaN is ever returned silently.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiffusionError {
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    #[error(transparent)]
    Igso3(#[from] Igso3Error),
    #[error("{what} is not finite")]
    NonFinite { what: &'static str },
    #[error(
        "rotation quaternion has norm {norm}, expected a unit quaternion (a rotation matrix must be orthonormal)"
    )]
    NotUnitRotation { norm: Real },
    #[error("inference step index {index} is outside 0..{n}")]
    BadStepIndex { index: usize, n: usize },
    #[error("{outputs} model outputs for {poses} poses")]
    LengthMismatch { outputs: usize, poses: usize },
}

/// One reverse step of the inference schedule, with its noise table.
#[derive(Debug, Clone)]
struct ReverseStep {
    transition: Transition,
    /// IGSO(3)(I, β̃); `None` when β̃ = 0 (the last step is deterministic).
    noise: Option<Igso3>,
}

/// The hybrid scheduler: schedule, inference steps and IGSO(3) tables.
#[derive(Debug)]
pub struct HybridScheduler {
    config: SchedulerConfig,
    schedule: NoiseSchedule,
    /// Inference timesteps, descending from T.
    timesteps: Vec<usize>,
    reverse: Vec<ReverseStep>,
    /// Forward tables IGSO(3)(I, 1−ᾱ_t), built on first use (training only).
    forward: Vec<OnceLock<Igso3>>,
}

/// Unit tolerance on input quaternions.
const UNIT_TOL: Real = 1e-3;

fn check_pose(p: &Pose) -> Result<(), DiffusionError> {
    if !p.translation.is_finite() {
        return Err(DiffusionError::NonFinite { what: "translation" });
    }
    let norm = p.rotation.length();
    if !norm.is_finite() {
        return Err(DiffusionError::NonFinite { what: "rotation" });
    }
    if (norm - 1.0).abs() > UNIT_TOL {
        return Err(DiffusionError::NotUnitRotation { norm });
    }
    Ok(())
}

fn gaussian3<R: Rng + ?Sized>(rng: &mut R) -> Vec3 {
    let mut g = || -> Real { StandardNormal.sample(rng) };
    Vec3::new(g(), g(), g())
}

impl HybridScheduler {
    /// Build the schedule and every reverse-step table (all ε² known now).
    pub fn new(config: SchedulerConfig) -> Result<HybridScheduler, DiffusionError> {
        let schedule = NoiseSchedule::new(config.beta, config.train_steps)?;
        let timesteps = schedule.set_timesteps(config.inference_steps)?;
        let mut reverse = Vec::with_capacity(timesteps.len());
        for (i, &t) in timesteps.iter().enumerate() {
            let prev = timesteps.get(i + 1).copied().unwrap_or(0);
            let transition = schedule.transition(t, prev)?;
            let noise = if transition.posterior_variance > 0.0 {
                Some(Igso3::new(transition.posterior_variance)?)
            } else {
                None
            };
            reverse.push(ReverseStep { transition, noise });
        }
        let forward = (0..=schedule.len()).map(|_| OnceLock::new()).collect();
        Ok(HybridScheduler {
            config,
            schedule,
            timesteps,
            reverse,
            forward,
        })
    }

    pub fn config(&self) -> &SchedulerConfig {
        &self.config
    }

    pub fn schedule(&self) -> &NoiseSchedule {
        &self.schedule
    }

    /// Inference timesteps, descending (the model is conditioned on these).
    pub fn timesteps(&self) -> &[usize] {
        &self.timesteps
    }

    fn forward_table(&self, t: usize) -> Result<&Igso3, DiffusionError> {
        let ab = self.schedule.alpha_bar(t)?;
        if t == 0 {
            return Err(ScheduleError::TimestepOutOfRange {
                t,
                t_max: self.schedule.len(),
            }
            .into());
        }
        if let Some(table) = self.forward[t].get() {
            return Ok(table);
        }
        let table = Igso3::new(1.0 - ab)?;
        Ok(self.forward[t].get_or_init(|| table))
    }

    /// Forward process q(T_t | T_0) for one pose: the noisy pose and its noise.
    pub fn add_noise<R: Rng + ?Sized>(
        &self,
        x0: &Pose,
        t: usize,
        rng: &mut R,
    ) -> Result<(Pose, Noise), DiffusionError> {
        check_pose(x0)?;
        let table = self.forward_table(t)?;
        let ab = self.schedule.alpha_bar(t)?;
        let (sa, sn) = (ab.sqrt() as Real, (1.0 - ab).sqrt() as Real);
        let eps_t = gaussian3(rng);
        let eps_r = table.sample_vector(rng);
        let translation = x0.translation * sa + eps_t * sn;
        let rotation = (lambda(sa, x0.rotation.normalize()) * so3_exp(eps_r)).normalize();
        Ok((pose(rotation, translation), [eps_t, eps_r]))
    }

    /// A draw from the prior at t = T: N(0, I) × IGSO(3)(I, 1 − ᾱ_T).
    pub fn sample_prior<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Pose, DiffusionError> {
        let t = self.schedule.len();
        let table = self.forward_table(t)?;
        Ok(pose(table.sample(rng), gaussian3(rng)))
    }

    /// x̂_0 implied by a model output at timestep `t` (translation, rotation).
    pub fn predict_x0(&self, output: &Noise, t: usize, x_t: &Pose) -> Result<Pose, DiffusionError> {
        let ab = self.schedule.alpha_bar(t)?;
        Ok(match self.config.prediction {
            PredictionType::Epsilon => {
                let (sa, sn) = (ab.sqrt() as Real, (1.0 - ab).sqrt() as Real);
                let t0 = (x_t.translation - output[0] * sn) / sa;
                let r0 = lambda(1.0 / sa, (x_t.rotation * so3_exp(-output[1])).normalize());
                pose(r0, t0)
            }
            PredictionType::Sample => pose(so3_exp(output[1]), output[0]),
        })
    }

    /// One reverse step `timesteps[index] → timesteps[index + 1]` (or 0) for one pose.
    pub fn step<R: Rng + ?Sized>(
        &self,
        output: &Noise,
        index: usize,
        x_t: &Pose,
        rng: &mut R,
    ) -> Result<Pose, DiffusionError> {
        let n = self.reverse.len();
        let rs = self
            .reverse
            .get(index)
            .ok_or(DiffusionError::BadStepIndex { index, n })?;
        check_pose(x_t)?;
        if !(output[0].is_finite() && output[1].is_finite()) {
            return Err(DiffusionError::NonFinite { what: "model output" });
        }
        let tr = &rs.transition;
        let x0 = self.predict_x0(output, tr.t, x_t)?;
        let (c0, ct) = (tr.coef_x0 as Real, tr.coef_xt as Real);
        let mean_t = x0.translation * c0 + x_t.translation * ct;
        let mean_r = (lambda(c0, x0.rotation) * lambda(ct, x_t.rotation)).normalize();
        let out = match &rs.noise {
            Some(table) => {
                let sd = (tr.posterior_variance.sqrt()) as Real;
                let z = gaussian3(rng);
                let e = table.sample(rng);
                pose((mean_r * e).normalize(), mean_t + z * sd)
            }
            None => pose(mean_r, mean_t),
        };
        if !(out.translation.is_finite() && out.rotation.is_finite()) {
            return Err(DiffusionError::NonFinite { what: "step result" });
        }
        Ok(out)
    }

    /// [`HybridScheduler::step`] over a batch, in order, from one RNG.
    pub fn step_batch<R: Rng + ?Sized>(
        &self,
        outputs: &[Noise],
        index: usize,
        x_t: &[Pose],
        rng: &mut R,
    ) -> Result<Vec<Pose>, DiffusionError> {
        if outputs.len() != x_t.len() {
            return Err(DiffusionError::LengthMismatch {
                outputs: outputs.len(),
                poses: x_t.len(),
            });
        }
        outputs
            .iter()
            .zip(x_t)
            .map(|(o, x)| self.step(o, index, x, rng))
            .collect()
    }

    /// The noise an oracle would predict at timestep `t` for a known target:
    /// ε = (x_t − √ᾱ x_0)/√(1−ᾱ), ε_R = log(λ(√ᾱ, R_0)⁻¹ R_t).
    pub fn oracle_noise(&self, target: &Pose, t: usize, x_t: &Pose) -> Result<Noise, DiffusionError> {
        let ab = self.schedule.alpha_bar(t)?;
        let (sa, sn) = (ab.sqrt() as Real, (1.0 - ab).sqrt() as Real);
        let eps_t = (x_t.translation - target.translation * sa) / sn;
        let eps_r = so3_log(lambda(sa, target.rotation).inverse() * x_t.rotation);
        Ok([eps_t, eps_r])
    }
}

/// Translation-only re-noising of the GDC correction (paper §V-C): the DDPM
/// forward step x' = √ᾱ_{t_c} x + √(1−ᾱ_{t_c}) z of a schedule whose β starts
/// at `beta_start` (m²; the paper's 3e-5) and rises linearly to 0.02 over 1000
/// steps (the diffusers DDPM defaults the paper's code builds on). Rotation is
/// left untouched: overlaps come from translation error (paper §V-C).
#[derive(Debug, Clone)]
pub struct TranslationRenoise {
    schedule: NoiseSchedule,
}

impl TranslationRenoise {
    pub const DEFAULT_BETA_START: f64 = 3e-5;
    /// Length of the re-noising schedule: `t_c` indexes it (1..=STEPS),
    /// independently of the reverse diffusion's step count.
    pub const STEPS: usize = 1000;

    pub fn new(beta_start: f64) -> Result<TranslationRenoise, ScheduleError> {
        Ok(TranslationRenoise {
            schedule: NoiseSchedule::new(
                BetaSchedule::Linear {
                    start: beta_start,
                    end: 0.02,
                },
                Self::STEPS,
            )?,
        })
    }

    /// Standard deviation of the perturbation at `t_c` (m).
    pub fn std_dev(&self, t_c: usize) -> Result<Real, ScheduleError> {
        Ok((1.0 - self.schedule.alpha_bar(t_c)?).sqrt() as Real)
    }

    /// Re-noise a translation at timestep `t_c` (≥ 1).
    pub fn renoise<R: Rng + ?Sized>(&self, x: Vec3, t_c: usize, rng: &mut R) -> Result<Vec3, ScheduleError> {
        if t_c == 0 {
            return Err(ScheduleError::TimestepOutOfRange {
                t: 0,
                t_max: self.schedule.len(),
            });
        }
        let ab = self.schedule.alpha_bar(t_c)?;
        Ok(x * ab.sqrt() as Real + gaussian3(rng) * (1.0 - ab).sqrt() as Real)
    }

    /// Re-noise only the translation of a pose.
    pub fn renoise_pose<R: Rng + ?Sized>(
        &self,
        p: &Pose,
        t_c: usize,
        rng: &mut R,
    ) -> Result<Pose, ScheduleError> {
        Ok(pose(p.rotation, self.renoise(p.translation, t_c, rng)?))
    }
}

/// A rotation is a unit quaternion (helper for callers building poses from matrices).
pub fn rotation_from_matrix(m: crate::geometry::Mat3) -> Result<Rot, DiffusionError> {
    let ortho = m.transpose() * m;
    let err = (ortho - crate::geometry::Mat3::IDENTITY)
        .abs()
        .to_cols_array()
        .iter()
        .fold(0.0f32, |a, &b| a.max(b));
    if !err.is_finite() {
        return Err(DiffusionError::NonFinite {
            what: "rotation matrix",
        });
    }
    if err > 1e-3 || m.determinant() < 0.0 {
        return Err(DiffusionError::NotUnitRotation { norm: 1.0 + err });
    }
    Ok(Rot::from_mat3(&m).normalize())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{geodesic_deg, random_rotation};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn scheduler(steps: usize) -> HybridScheduler {
        HybridScheduler::new(SchedulerConfig::default_for(steps)).unwrap()
    }

    fn target(rng: &mut ChaCha8Rng) -> Pose {
        pose(random_rotation(rng), Vec3::new(0.4, -0.7, 1.1))
    }

    #[test]
    fn forward_translation_marginal_matches() {
        let s = scheduler(50);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let x0 = target(&mut rng);
        for t in [1, 10, 25, 50] {
            let ab = s.schedule().alpha_bar(t).unwrap();
            let n = 40_000;
            let xs: Vec<Vec3> = (0..n)
                .map(|_| s.add_noise(&x0, t, &mut rng).unwrap().0.translation)
                .collect();
            let mean = xs.iter().copied().sum::<Vec3>() / n as Real;
            let var = xs.iter().map(|x| (*x - mean) * (*x - mean)).sum::<Vec3>() / n as Real;
            let want_mean = x0.translation * ab.sqrt() as Real;
            let sd = (1.0 - ab).sqrt() as Real;
            assert!(
                (mean - want_mean).abs().max_element() < 5.0 * sd / (n as Real).sqrt() + 1e-6,
                "t={t}: {mean} vs {want_mean}"
            );
            for v in var.to_array() {
                assert!(
                    (v / (1.0 - ab) as Real - 1.0).abs() < 0.04,
                    "t={t}: var {v} vs {}",
                    1.0 - ab
                );
            }
        }
    }

    #[test]
    fn oracle_noise_recovers_x0_in_one_step() {
        let s = scheduler(50);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..200 {
            let x0 = target(&mut rng);
            for t in [1, 5, 20, 35] {
                let (xt, noise) = s.add_noise(&x0, t, &mut rng).unwrap();
                let x0_hat = s.predict_x0(&noise, t, &xt).unwrap();
                assert!(x0_hat.translation.distance(x0.translation) < 1e-4 * (1.0 + t as Real));
                let d = geodesic_deg(x0_hat.rotation, x0.rotation);
                assert!(d < 0.5, "t={t}: rotation off by {d}°");
            }
        }
    }

    #[test]
    fn full_chain_with_an_oracle_converges_to_the_target() {
        for steps in [50, 10] {
            let cfg = SchedulerConfig {
                inference_steps: steps,
                ..SchedulerConfig::default_for(50)
            };
            let s = HybridScheduler::new(cfg).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            for _ in 0..50 {
                let goal = target(&mut rng);
                let mut x = s.sample_prior(&mut rng).unwrap();
                for (i, &t) in s.timesteps().iter().enumerate() {
                    let out = s.oracle_noise(&goal, t, &x).unwrap();
                    x = s.step(&out, i, &x, &mut rng).unwrap();
                }
                assert!(
                    x.translation.distance(goal.translation) < 1e-3,
                    "{} steps: {:?}",
                    steps,
                    x.translation
                );
                assert!(geodesic_deg(x.rotation, goal.rotation) < 0.5);
            }
        }
    }

    #[test]
    fn zero_denoiser_step_has_the_posterior_moments() {
        // With ε̂ = 0: x̂_0 = x_t/√ᾱ_t, so x_prev ~ N((c₀/√ᾱ_t + c_t) x_t, β̃).
        let s = scheduler(50);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let xt = s.sample_prior(&mut rng).unwrap();
        let tr = s.schedule().transition(50, 49).unwrap();
        let k = (tr.coef_x0 / tr.alpha_bar_t.sqrt() + tr.coef_xt) as Real;
        let n = 40_000;
        let xs: Vec<Vec3> = (0..n)
            .map(|_| s.step(&[Vec3::ZERO; 2], 0, &xt, &mut rng).unwrap().translation)
            .collect();
        let mean = xs.iter().copied().sum::<Vec3>() / n as Real;
        let var = xs.iter().map(|x| (*x - mean).length_squared()).sum::<Real>() / (3 * n) as Real;
        let sd = tr.posterior_variance.sqrt() as Real;
        assert!((mean - xt.translation * k).abs().max_element() < 5.0 * sd / (n as Real).sqrt() + 1e-4);
        assert!(
            (var / tr.posterior_variance as Real - 1.0).abs() < 0.03,
            "var {var}"
        );
        // The prior itself: unit translation variance.
        let ps: Vec<Vec3> = (0..n)
            .map(|_| s.sample_prior(&mut rng).unwrap().translation)
            .collect();
        let pv = ps.iter().map(|x| x.length_squared()).sum::<Real>() / (3 * n) as Real;
        assert!((pv - 1.0).abs() < 0.03, "prior variance {pv}");
    }

    #[test]
    fn rotation_posterior_mean_limit_cases() {
        let s = scheduler(50);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let r = random_rotation(&mut rng);
        // At t = 1 the posterior mean is R̂_0: λ(1, R̂_0)·λ(0, R_t).
        let tr = s.schedule().transition(1, 0).unwrap();
        let m = lambda(tr.coef_x0 as Real, r) * lambda(tr.coef_xt as Real, random_rotation(&mut rng));
        assert!(geodesic_deg(m, r) < 1e-3);
        // If R̂_0 = R_t = I, the mean is I at every step.
        for i in 0..50 {
            let tr = s.reverse[i].transition;
            let m = lambda(tr.coef_x0 as Real, Rot::IDENTITY) * lambda(tr.coef_xt as Real, Rot::IDENTITY);
            assert!(geodesic_deg(m, Rot::IDENTITY) < 1e-4);
        }
    }

    #[test]
    fn same_seed_same_chain() {
        let s = scheduler(20);
        let run = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let xs: Vec<Pose> = (0..8).map(|_| s.sample_prior(&mut rng).unwrap()).collect();
            let outs = vec![[Vec3::new(0.1, 0.0, -0.2), Vec3::new(0.0, 0.05, 0.0)]; 8];
            s.step_batch(&outs, 0, &xs, &mut rng).unwrap()
        };
        assert_eq!(run(9), run(9));
        assert_ne!(run(9), run(10));
    }

    #[test]
    fn renoise_moves_only_translation_by_the_schedule() {
        let r = TranslationRenoise::new(TranslationRenoise::DEFAULT_BETA_START).unwrap();
        // t_c = 1: ᾱ_1 = 1 − 3e-5, σ = √3e-5 ≈ 5.48 mm.
        assert!((r.std_dev(1).unwrap() - 3e-5f32.sqrt()).abs() < 1e-7);
        assert!(r.std_dev(10).unwrap() > r.std_dev(2).unwrap());
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let p = pose(random_rotation(&mut rng), Vec3::new(0.1, 0.2, 0.3));
        let n = 20_000;
        let mut sum = Vec3::ZERO;
        let mut sq = 0.0;
        for _ in 0..n {
            let q = r.renoise_pose(&p, 1, &mut rng).unwrap();
            assert_eq!(q.rotation, p.rotation);
            let d = q.translation - p.translation;
            sum += d;
            sq += d.length_squared();
        }
        let var = sq / (3 * n) as Real;
        assert!((var / 3e-5 - 1.0).abs() < 0.03, "variance {var}");
        assert!((sum / n as Real).length() < 2e-4);
        assert!(r.renoise(Vec3::ZERO, 0, &mut rng).is_err());
        assert!(r.renoise(Vec3::ZERO, 1001, &mut rng).is_err());
    }

    #[test]
    fn bad_input_is_typed_never_nan() {
        let s = scheduler(10);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let good = pose(Rot::IDENTITY, Vec3::ZERO);
        assert!(matches!(
            s.add_noise(&good, 0, &mut rng),
            Err(DiffusionError::Schedule(_))
        ));
        assert!(matches!(
            s.add_noise(&good, 11, &mut rng),
            Err(DiffusionError::Schedule(_))
        ));
        let nan = pose(Rot::IDENTITY, Vec3::new(f32::NAN, 0.0, 0.0));
        assert!(matches!(
            s.add_noise(&nan, 3, &mut rng),
            Err(DiffusionError::NonFinite { .. })
        ));
        let skew = Pose {
            rotation: Rot::from_xyzw(0.0, 0.0, 0.0, 2.0),
            ..good
        };
        assert!(matches!(
            s.add_noise(&skew, 3, &mut rng),
            Err(DiffusionError::NotUnitRotation { .. })
        ));
        assert!(matches!(
            s.step(&[Vec3::NAN, Vec3::ZERO], 0, &good, &mut rng),
            Err(DiffusionError::NonFinite { .. })
        ));
        assert!(matches!(
            s.step(&[Vec3::ZERO; 2], 10, &good, &mut rng),
            Err(DiffusionError::BadStepIndex { .. })
        ));
        assert!(matches!(
            s.step_batch(&[[Vec3::ZERO; 2]], 0, &[], &mut rng),
            Err(DiffusionError::LengthMismatch { .. })
        ));
        let sheared = crate::geometry::Mat3::from_cols(Vec3::X, Vec3::new(0.5, 1.0, 0.0), Vec3::Z);
        assert!(rotation_from_matrix(sheared).is_err());
        let mirror = crate::geometry::Mat3::from_diagonal(Vec3::new(1.0, 1.0, -1.0));
        assert!(rotation_from_matrix(mirror).is_err());
        assert!(rotation_from_matrix(crate::geometry::Mat3::IDENTITY).is_ok());
    }
}
