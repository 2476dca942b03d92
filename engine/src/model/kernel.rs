//! Dense layers on plain `f32` slices for inference, with the instruction set
//! picked at run time (AVX-512, AVX2 + FMA, or portable code).
//!
//! Why by hand: the denoiser's matmuls at K = 32 are 32–160 rows of 128–640
//! columns, below the size where burn-flex splits a matmul across threads or
//! amortises its per-op cost, and the diffusion must give every row the same
//! bits whatever its batch mates. Here every output element is one sequential
//! fused multiply-add chain over the input index, starting at 0, then the bias:
//! the same arithmetic for a row alone, in a tile of four, or in the column
//! tail, so a row's result never depends on the other rows (tested below, and
//! end to end by `tests/tests/isolation.rs`).
//!
//! The binary is built for baseline x86-64 (no `target-cpu`); the wide paths
//! are `#[target_feature]` functions entered only after `is_x86_feature_detected!`
//! says the CPU has them. That call is the module's one use of `unsafe`.
#![allow(unsafe_code)]

/// Which code path [`Dense::forward`] runs. Results are bit-identical between
/// the two FMA paths; the portable path rounds each product (no FMA) and so
/// differs from them in the last bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512F (+VL, AVX2, FMA): 512-bit vectors.
    Avx512,
    /// AVX2 + FMA: 256-bit vectors.
    Avx2Fma,
    /// No SIMD assumption beyond the target's baseline; plain multiply-add.
    Portable,
}

impl Isa {
    /// The best path this CPU supports.
    pub fn detect() -> Isa {
        *Self::available().first().unwrap_or(&Isa::Portable)
    }

    /// Every path this CPU can run, best first (`Portable` always last).
    pub fn available() -> Vec<Isa> {
        let mut v = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                v.push(Isa::Avx512);
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                v.push(Isa::Avx2Fma);
            }
        }
        v.push(Isa::Portable);
        v
    }

    /// A short name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2Fma => "avx2+fma",
            Isa::Portable => "portable",
        }
    }
}

/// `y = x·W + b` with `W` stored `[k, n]` row-major (burn's `Linear` layout).
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    pub k: usize,
    pub n: usize,
    pub w: Vec<f32>,
    pub b: Vec<f32>,
}

impl Dense {
    /// A layer from its weight (`k × n`, row-major) and bias (`n`).
    pub fn new(k: usize, n: usize, w: Vec<f32>, b: Vec<f32>) -> Dense {
        assert_eq!(w.len(), k * n, "dense weight is not {k}×{n}");
        assert_eq!(b.len(), n, "dense bias is not {n} long");
        Dense { k, n, w, b }
    }

    /// `rows` rows of `x` (`rows × k`) into `y` (`rows × n`); `relu` clamps
    /// negatives to 0 and keeps NaN (so a non-finite row stays detectable).
    pub fn forward(&self, isa: Isa, x: &[f32], rows: usize, y: &mut [f32], relu: bool) {
        assert!(
            x.len() >= rows * self.k && y.len() >= rows * self.n,
            "dense buffers too short"
        );
        let (x, y) = (&x[..rows * self.k], &mut y[..rows * self.n]);
        match isa {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                assert!(
                    Isa::available().contains(&Isa::Avx512),
                    "AVX-512 path on a CPU without it"
                );
                // SAFETY: the CPU supports every feature the function enables (checked above).
                unsafe { dense_avx512(self, x, y, relu) }
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2Fma => {
                assert!(
                    Isa::available().contains(&Isa::Avx2Fma),
                    "AVX2 path on a CPU without it"
                );
                // SAFETY: as above.
                unsafe { dense_avx2(self, x, y, relu) }
            }
            _ => dense_rows::<false, 16>(self, x, y, relu),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
fn dense_avx512(l: &Dense, x: &[f32], y: &mut [f32], relu: bool) {
    dense_rows::<true, 32>(l, x, y, relu)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn dense_avx2(l: &Dense, x: &[f32], y: &mut [f32], relu: bool) {
    dense_rows::<true, 16>(l, x, y, relu)
}

/// Rows in tiles of [`MR`], then one at a time.
const MR: usize = 4;

#[inline(always)]
fn dense_rows<const FMA: bool, const NR: usize>(l: &Dense, x: &[f32], y: &mut [f32], relu: bool) {
    let (k, n) = (l.k, l.n);
    let rows = x.len() / k.max(1);
    let mut r = 0;
    while r + MR <= rows {
        tile::<MR, FMA, NR>(l, &x[r * k..(r + MR) * k], &mut y[r * n..(r + MR) * n], relu);
        r += MR;
    }
    while r < rows {
        tile::<1, FMA, NR>(l, &x[r * k..(r + 1) * k], &mut y[r * n..(r + 1) * n], relu);
        r += 1;
    }
}

#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

#[inline(always)]
fn finish(acc: f32, bias: f32, relu: bool) -> f32 {
    let v = acc + bias;
    if relu && v < 0.0 { 0.0 } else { v }
}

/// `M` rows × all columns: `NR`-wide column blocks in registers, then the
/// column tail element by element (same chain of operations per element).
#[inline(always)]
fn tile<const M: usize, const FMA: bool, const NR: usize>(l: &Dense, x: &[f32], y: &mut [f32], relu: bool) {
    let (k, n) = (l.k, l.n);
    let xr: [&[f32]; M] = std::array::from_fn(|r| &x[r * k..(r + 1) * k]);
    let mut j = 0;
    while j + NR <= n {
        let mut acc = [[0f32; NR]; M];
        for kk in 0..k {
            let w: &[f32; NR] = l.w[kk * n + j..kk * n + j + NR].try_into().expect("NR columns");
            for r in 0..M {
                let xv = xr[r][kk];
                for c in 0..NR {
                    acc[r][c] = madd::<FMA>(xv, w[c], acc[r][c]);
                }
            }
        }
        for r in 0..M {
            let out: &mut [f32; NR] = (&mut y[r * n + j..r * n + j + NR])
                .try_into()
                .expect("NR columns");
            for c in 0..NR {
                out[c] = finish(acc[r][c], l.b[j + c], relu);
            }
        }
        j += NR;
    }
    for c in j..n {
        for r in 0..M {
            let mut a = 0f32;
            for kk in 0..k {
                a = madd::<FMA>(xr[r][kk], l.w[kk * n + c], a);
            }
            y[r * n + c] = finish(a, l.b[c], relu);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn layer(k: usize, n: usize, seed: u64) -> Dense {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let w = (0..k * n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let b = (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        Dense::new(k, n, w, b)
    }

    fn input(rows: usize, k: usize, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..rows * k).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    /// Reference in f64.
    fn reference(l: &Dense, x: &[f32], rows: usize) -> Vec<f64> {
        let mut y = vec![0f64; rows * l.n];
        for r in 0..rows {
            for c in 0..l.n {
                let mut a = l.b[c] as f64;
                for kk in 0..l.k {
                    a += x[r * l.k + kk] as f64 * l.w[kk * l.n + c] as f64;
                }
                y[r * l.n + c] = a;
            }
        }
        y
    }

    #[test]
    fn every_path_matches_an_f64_reference() {
        // Shapes of the denoiser, including column tails (6, 388) and odd row counts.
        for (k, n, rows) in [
            (9, 128, 7),
            (128, 388, 33),
            (640, 256, 5),
            (256, 6, 3),
            (64, 128, 1),
        ] {
            let l = layer(k, n, 1);
            let x = input(rows, k, 2);
            let want = reference(&l, &x, rows);
            for isa in Isa::available() {
                let mut y = vec![f32::NAN; rows * n];
                l.forward(isa, &x, rows, &mut y, false);
                for (a, b) in y.iter().zip(&want) {
                    let tol = 1e-5 * (k as f64).sqrt() * (1.0 + b.abs());
                    assert!(((*a as f64) - b).abs() <= tol, "{isa:?} {k}×{n}: {a} vs {b}");
                }
            }
        }
    }

    #[test]
    fn the_fma_paths_agree_bit_for_bit_and_rows_do_not_depend_on_their_mates() {
        let l = layer(128, 300, 3);
        let x = input(11, 128, 4);
        let isas: Vec<Isa> = Isa::available();
        let mut full = vec![0f32; 11 * 300];
        l.forward(isas[0], &x, 11, &mut full, true);
        for isa in isas.iter().copied().filter(|i| *i != Isa::Portable) {
            let mut y = vec![0f32; 11 * 300];
            l.forward(isa, &x, 11, &mut y, true);
            assert_eq!(y, full, "{isa:?} differs from {:?}", isas[0]);
        }
        for isa in isas {
            let mut all = vec![0f32; 11 * 300];
            l.forward(isa, &x, 11, &mut all, true);
            // Row 9 alone, and rows 5..11 (row 9 then sits in a different tile position).
            let mut alone = vec![0f32; 300];
            l.forward(isa, &x[9 * 128..10 * 128], 1, &mut alone, true);
            assert_eq!(alone[..], all[9 * 300..10 * 300], "{isa:?}: row alone differs");
            let mut part = vec![0f32; 6 * 300];
            l.forward(isa, &x[5 * 128..], 6, &mut part, true);
            assert_eq!(part[..], all[5 * 300..], "{isa:?}: rows in other tiles differ");
        }
    }

    #[test]
    fn relu_clamps_negatives_and_keeps_nan() {
        let l = Dense::new(1, 3, vec![1.0, -1.0, 1.0], vec![0.0, 0.0, 0.0]);
        for isa in Isa::available() {
            let mut y = vec![0f32; 6];
            l.forward(isa, &[2.0, f32::NAN], 2, &mut y, true);
            assert_eq!(&y[..3], &[2.0, 0.0, 2.0]);
            assert!(y[3..].iter().all(|v| v.is_nan()), "{isa:?}: {y:?}");
        }
    }
}
