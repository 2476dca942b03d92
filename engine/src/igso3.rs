//! The isotropic Gaussian on SO(3), IGSO(3)(I, ε²) (paper eq. 1; Leach et al. 2022).
//!
//! A sample is an axis drawn uniformly on S² and an angle ω ∈ [0, π] with density
//!
//! ```text
//! f(ω) = (1 − cos ω)/π · Σ_l (2l+1) e^{−l(l+1)ε²} sin((l+½)ω) / sin(ω/2).
//! ```
//!
//! The series needs ~√(30/ε²) terms and its terms cancel for small ε, so below
//! [`SERIES_MIN_EPS2`] the closed form of the heat kernel's image sum is used:
//!
//! ```text
//! f(ω) ≈ (1 − cos ω)/π · √π ε⁻³ e^{ε²/4}
//!        · [ω e^{−(ω/2)²/ε²} − (ω−2π) e^{−(ω/2−π)²/ε²} − (ω+2π) e^{−(ω/2+π)²/ε²}] / (2 sin(ω/2))
//! ```
//!
//! whose neglected images are below e^{−4π²/ε²}. Both forms are tested against
//! each other where both are accurate.
//!
//! Every ε² used by training and inference is known at start-up, so sampling
//! goes through a precomputed inverse-CDF table: one uniform draw and a binary
//! search per sample.

use rand::{Rng, RngExt};

use crate::geometry::{Real, Rot, Vec3, random_unit_vector, so3_exp};

/// Below this ε² the closed form replaces the series.
pub const SERIES_MIN_EPS2: f64 = 0.05;
/// Cells of the CDF grid.
pub const TABLE_CELLS: usize = 4096;
/// Relative truncation tolerance of the series.
const SERIES_TOL: f64 = 1e-14;
/// Beyond this many standard deviations of the small-ε angle (≈ χ₃ with scale √2·ε)
/// the density is below 1e-40 and the table stops.
const TAIL_SIGMAS: f64 = 12.0;

/// Why an IGSO(3) distribution cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Igso3Error {
    #[error("IGSO(3) variance ε² must be finite and > 0, got {0}")]
    BadVariance(f64),
}

fn check(eps2: f64) -> Result<(), Igso3Error> {
    if eps2.is_finite() && eps2 > 0.0 {
        Ok(())
    } else {
        Err(Igso3Error::BadVariance(eps2))
    }
}

/// The angle density f(ω) for ω ∈ [0, π] (0 outside).
pub fn angle_density(omega: f64, eps2: f64) -> Result<f64, Igso3Error> {
    check(eps2)?;
    if !(0.0..=std::f64::consts::PI).contains(&omega) || omega == 0.0 {
        return Ok(0.0);
    }
    let haar = (1.0 - omega.cos()) / std::f64::consts::PI;
    let f = if eps2 < SERIES_MIN_EPS2 {
        closed_form(omega, eps2)
    } else {
        series(omega, eps2)
    };
    // Round-off can leave a tiny negative tail; a density is never negative.
    Ok((haar * f).max(0.0))
}

/// Σ_l (2l+1) e^{−l(l+1)ε²} sin((l+½)ω)/sin(ω/2), truncated once the
/// largest possible remaining term, (2l+1)² e^{−l(l+1)ε²}, is negligible.
pub fn series(omega: f64, eps2: f64) -> f64 {
    let s = (0.5 * omega).sin();
    let mut sum = 0.0;
    for l in 0..100_000u32 {
        let lf = l as f64;
        let w = (2.0 * lf + 1.0) * (-lf * (lf + 1.0) * eps2).exp();
        let ratio = if s.abs() < 1e-12 {
            2.0 * lf + 1.0
        } else {
            ((lf + 0.5) * omega).sin() / s
        };
        sum += w * ratio;
        if l > 2 && w * (2.0 * lf + 1.0) < SERIES_TOL * sum.abs().max(1.0) {
            break;
        }
    }
    sum
}

/// The small-ε closed form of the same sum (three images of the heat kernel).
pub fn closed_form(omega: f64, eps2: f64) -> f64 {
    use std::f64::consts::PI;
    let eps = eps2.sqrt();
    let g = |x: f64| (-(x * x) / eps2).exp();
    let bracket = omega * g(0.5 * omega)
        - (omega - 2.0 * PI) * g(0.5 * omega - PI)
        - (omega + 2.0 * PI) * g(0.5 * omega + PI);
    PI.sqrt() / (eps * eps2) * (0.25 * eps2).exp() * bracket / (2.0 * (0.5 * omega).sin())
}

/// Upper end of the ω range that carries probability for this ε².
fn omega_max(eps2: f64) -> f64 {
    (TAIL_SIGMAS * (2.0 * eps2).sqrt()).min(std::f64::consts::PI)
}

/// Inverse-CDF sampler of IGSO(3)(I, ε²), built once.
#[derive(Debug, Clone)]
pub struct Igso3 {
    eps2: f64,
    /// Grid nodes ω_0 = 0 < … < ω_N.
    omegas: Vec<f64>,
    /// Normalised CDF at the nodes (cdf[0] = 0, cdf[N] = 1).
    cdf: Vec<f64>,
    /// ∫ f over [0, π] before normalisation (≈ 1; a check of the density).
    mass: f64,
}

impl Igso3 {
    /// Tabulate the CDF on a grid of [`TABLE_CELLS`] cells (Simpson per cell).
    pub fn new(eps2: f64) -> Result<Igso3, Igso3Error> {
        check(eps2)?;
        let hi = omega_max(eps2);
        let n = TABLE_CELLS;
        let h = hi / n as f64;
        let f = |w: f64| angle_density(w, eps2).expect("ε² checked above");
        let omegas: Vec<f64> = (0..=n).map(|i| i as f64 * h).collect();
        let mut cdf = Vec::with_capacity(n + 1);
        cdf.push(0.0);
        let mut acc = 0.0;
        let mut left = f(0.0);
        for i in 0..n {
            let mid = f(omegas[i] + 0.5 * h);
            let right = f(omegas[i + 1]);
            acc += h / 6.0 * (left + 4.0 * mid + right);
            cdf.push(acc);
            left = right;
        }
        let mass = acc;
        for c in &mut cdf {
            *c /= mass;
        }
        Ok(Igso3 {
            eps2,
            omegas,
            cdf,
            mass,
        })
    }

    pub fn eps2(&self) -> f64 {
        self.eps2
    }

    /// The density's integral before normalisation (1 for a correct density).
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// CDF of the angle at ω (linear between grid nodes).
    pub fn cdf(&self, omega: f64) -> f64 {
        if omega <= 0.0 {
            return 0.0;
        }
        let last = *self.omegas.last().expect("non-empty grid");
        if omega >= last {
            return 1.0;
        }
        let h = self.omegas[1];
        let i = ((omega / h) as usize).min(self.omegas.len() - 2);
        let t = (omega - self.omegas[i]) / h;
        self.cdf[i] + t * (self.cdf[i + 1] - self.cdf[i])
    }

    /// The angle whose CDF is `u` ∈ [0, 1).
    pub fn inverse_cdf(&self, u: f64) -> f64 {
        let i = self.cdf.partition_point(|&c| c <= u).clamp(1, self.cdf.len() - 1);
        let (c0, c1) = (self.cdf[i - 1], self.cdf[i]);
        let t = if c1 > c0 { (u - c0) / (c1 - c0) } else { 0.0 };
        self.omegas[i - 1] + t * (self.omegas[i] - self.omegas[i - 1])
    }

    /// One rotation angle.
    pub fn sample_angle<R: Rng + ?Sized>(&self, rng: &mut R) -> Real {
        self.inverse_cdf(rng.random::<f64>()) as Real
    }

    /// One rotation vector (uniform axis × IGSO(3) angle).
    pub fn sample_vector<R: Rng + ?Sized>(&self, rng: &mut R) -> Vec3 {
        let w = self.sample_angle(rng);
        random_unit_vector(rng) * w
    }

    /// One rotation.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Rot {
        so3_exp(self.sample_vector(rng))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use std::f64::consts::PI;

    /// ∫_0^π f by composite Simpson on `n` panels — independent of the table grid.
    fn integrate(eps2: f64, upto: f64, n: usize) -> f64 {
        let h = upto / n as f64;
        let f = |w: f64| angle_density(w, eps2).unwrap();
        (0..n)
            .map(|i| {
                let a = i as f64 * h;
                h / 6.0 * (f(a) + 4.0 * f(a + 0.5 * h) + f(a + h))
            })
            .sum()
    }

    const EPS2S: [f64; 6] = [1e-4, 0.01, 0.1, 0.5, 1.0, 2.0];

    #[test]
    fn density_is_nonnegative_and_integrates_to_one() {
        for eps2 in EPS2S {
            let mass = integrate(eps2, PI, 200_000);
            assert!((mass - 1.0).abs() < 1e-4, "ε²={eps2}: ∫f = {mass}");
            for i in 0..=20_000 {
                let w = PI * i as f64 / 20_000.0;
                let f = angle_density(w, eps2).unwrap();
                assert!(f >= 0.0 && f.is_finite(), "ε²={eps2}: f({w}) = {f}");
            }
            let table = Igso3::new(eps2).unwrap();
            assert!(
                (table.mass() - 1.0).abs() < 1e-4,
                "ε²={eps2}: table mass {}",
                table.mass()
            );
        }
    }

    #[test]
    fn series_and_closed_form_agree_where_both_hold() {
        for eps2 in [0.02, 0.05, 0.1, 0.3] {
            for i in 1..200 {
                let w = PI * i as f64 / 200.0;
                let (s, c) = (series(w, eps2), closed_form(w, eps2));
                let scale = s.abs().max(1e-3);
                assert!(
                    (s - c).abs() / scale < 1e-8,
                    "ε²={eps2}, ω={w}: series {s} vs closed form {c}"
                );
            }
        }
    }

    /// Kolmogorov–Smirnov: 100k table samples against the CDF integrated independently.
    #[test]
    fn sampler_matches_the_density_ks() {
        let n = 100_000;
        // Critical value at α = 0.001 is 1.95/√n ≈ 0.0062.
        let crit = 1.95 / (n as f64).sqrt();
        for (k, eps2) in EPS2S.into_iter().enumerate() {
            let table = Igso3::new(eps2).unwrap();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + k as u64);
            let mut xs: Vec<f64> = (0..n).map(|_| table.sample_angle(&mut rng) as f64).collect();
            xs.sort_by(f64::total_cmp);
            let hi = omega_max(eps2);
            // Reference CDF on a fine independent grid, evaluated by interpolation.
            let m = 20_000;
            let h = hi / m as f64;
            let mut reference = vec![0.0; m + 1];
            for i in 0..m {
                reference[i + 1] = reference[i] + integrate_cell(eps2, i as f64 * h, h);
            }
            let total = reference[m];
            let cdf = |x: f64| {
                let i = ((x / h) as usize).min(m - 1);
                let t = (x - i as f64 * h) / h;
                (reference[i] + t * (reference[i + 1] - reference[i])) / total
            };
            let d = xs
                .iter()
                .enumerate()
                .map(|(i, &x)| {
                    let f = cdf(x);
                    (f - i as f64 / n as f64)
                        .abs()
                        .max(((i + 1) as f64 / n as f64 - f).abs())
                })
                .fold(0.0, f64::max);
            assert!(d < crit, "ε²={eps2}: KS D = {d:.5} ≥ {crit:.5}");
        }
    }

    fn integrate_cell(eps2: f64, a: f64, h: f64) -> f64 {
        let f = |w: f64| angle_density(w, eps2).unwrap();
        h / 6.0 * (f(a) + 4.0 * f(a + 0.5 * h) + f(a + h))
    }

    /// Largest gap between a table's angle CDF and the Haar CDF (ω − sin ω)/π.
    fn haar_gap(table: &Igso3) -> f64 {
        (1..1000)
            .map(|i| {
                let w = PI * i as f64 / 1000.0;
                (table.cdf(w) - (w - w.sin()) / PI).abs()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn large_variance_approaches_the_haar_measure() {
        // At ε² = 10 the l = 1 term is e^{-20}·3.
        let d = haar_gap(&Igso3::new(10.0).unwrap());
        assert!(d < 1e-5, "max CDF gap to Haar {d}");
        // And ε² = 2 is already within a few percent.
        let d2 = haar_gap(&Igso3::new(2.0).unwrap());
        assert!(d2 < 0.06, "ε²=2: gap {d2}");
    }

    #[test]
    fn small_variance_is_the_euclidean_heat_kernel() {
        // Rotation vector ≈ N(0, 2ε² I): E|ω| = 4ε/√π, E|ω|² = 6ε².
        let eps2: f64 = 1e-4;
        let table = Igso3::new(eps2).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let n = 100_000;
        let v: Vec<Vec3> = (0..n).map(|_| table.sample_vector(&mut rng)).collect();
        let mean_angle = v.iter().map(|x| x.length() as f64).sum::<f64>() / n as f64;
        let expect = 4.0 * eps2.sqrt() / PI.sqrt();
        assert!(
            (mean_angle - expect).abs() / expect < 0.01,
            "mean angle {mean_angle} vs {expect}"
        );
        let var_x = v.iter().map(|x| (x.x as f64).powi(2)).sum::<f64>() / n as f64;
        assert!((var_x - 2.0 * eps2).abs() / (2.0 * eps2) < 0.02, "var {var_x}");
        let mean_x = v.iter().map(|x| x.x as f64).sum::<f64>() / n as f64;
        assert!(
            mean_x.abs() < 4.0 * (2.0 * eps2 / n as f64).sqrt(),
            "mean {mean_x}"
        );
    }

    #[test]
    fn bad_variances_are_typed_errors() {
        for e in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(Igso3::new(e), Err(Igso3Error::BadVariance(_))), "{e}");
            assert!(angle_density(1.0, e).is_err());
        }
    }

    #[test]
    fn same_seed_same_samples() {
        let t = Igso3::new(0.3).unwrap();
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut b = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for _ in 0..100 {
            assert_eq!(t.sample(&mut a), t.sample(&mut b));
        }
    }
}
