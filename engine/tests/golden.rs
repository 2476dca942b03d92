//! Golden values computed independently with mpmath (`golden/golden.py`, output in
//! `golden/golden.txt`): the IGSO(3) density of paper eq. 1 by its series at 50 digits,
//! and ᾱ_t of linear β schedules by direct products.

// The literals are mpmath's 17 significant digits, copied verbatim from golden.txt.
#![allow(clippy::excessive_precision)]

use lhgd_engine::igso3::angle_density;
use lhgd_engine::schedule::{BetaSchedule, NoiseSchedule};

/// (ε², ω, f(ω))
const DENSITY: [(f64, f64, f64); 25] = [
    (0.01, 0.05, 0.66409799308492107),
    (0.01, 0.3, 2.6725811554466342),
    (0.01, 1.0, 3.7659098294200458e-9),
    (0.01, 2.0, 3.542974545871028e-41),
    (0.01, 3.0, 9.5960519647112698e-45),
    (0.1, 0.05, 0.022721283379779155),
    (0.1, 0.3, 0.65486058772437608),
    (0.1, 1.0, 0.71989206364149021),
    (0.1, 2.0, 0.0013976767722788373),
    (0.1, 3.0, 9.3802326615225508e-9),
    (0.5, 0.05, 0.0022572458495855078),
    (0.5, 0.3, 0.077499062820834096),
    (0.5, 1.0, 0.52581634044212181),
    (0.5, 2.0, 0.41252470690276028),
    (0.5, 3.0, 0.087137393996505109),
    (1.0, 0.05, 0.00090664272146001367),
    (1.0, 0.3, 0.031824848082712701),
    (1.0, 1.0, 0.27219291534803084),
    (1.0, 2.0, 0.47511514965455246),
    (1.0, 3.0, 0.38876204960333372),
    (2.0, 0.05, 0.00046338517787975147),
    (2.0, 0.3, 0.01649256365364518),
    (2.0, 1.0, 0.16306036810002859),
    (2.0, 2.0, 0.45491161088178734),
    (2.0, 3.0, 0.59934395071495889),
];

/// (β_start, β_end, T, t, ᾱ_t)
const ALPHA_BAR: [(f64, f64, usize, usize, f64); 15] = [
    (1e-4, 0.02, 1000, 1, 0.9999),
    (1e-4, 0.02, 1000, 2, 0.99978009207207207),
    (1e-4, 0.02, 1000, 10, 0.99810520478583462),
    (1e-4, 0.02, 1000, 500, 0.078587242881778237),
    (1e-4, 0.02, 1000, 1000, 4.0358297653756833e-5),
    (0.002, 0.4, 50, 1, 0.998),
    (0.002, 0.4, 50, 2, 0.98789779591836735),
    (0.002, 0.4, 50, 10, 0.67295058344970749),
    (0.002, 0.4, 50, 25, 0.069088983062072695),
    (0.002, 0.4, 50, 50, 7.7447656992267373e-6),
    (3e-5, 0.02, 1000, 1, 0.99997),
    (3e-5, 0.02, 1000, 2, 0.99992001150970971),
    (3e-5, 0.02, 1000, 10, 0.99880108128929621),
    (3e-5, 0.02, 1000, 500, 0.080687749674542241),
    (3e-5, 0.02, 1000, 1000, 4.1805754917628429e-5),
];

#[test]
fn igso3_density_matches_mpmath() {
    for (eps2, omega, want) in DENSITY {
        let got = angle_density(omega, eps2).unwrap();
        // Relative 1e-9, with an absolute floor at f64 round-off of the series (terms are O(10)).
        let tol = 1e-9 * want.abs() + 1e-14;
        assert!(
            (got - want).abs() <= tol,
            "f({omega}; ε²={eps2}) = {got:e}, mpmath {want:e}"
        );
    }
}

#[test]
fn alpha_bar_matches_mpmath() {
    for (start, end, t_max, t, want) in ALPHA_BAR {
        let s = NoiseSchedule::new(BetaSchedule::Linear { start, end }, t_max).unwrap();
        let got = s.alpha_bar(t).unwrap();
        assert!(
            (got - want).abs() <= 1e-12 * want.max(1e-3),
            "ᾱ_{t} (β {start}..{end}, T={t_max}) = {got:e}, mpmath {want:e}"
        );
    }
}
