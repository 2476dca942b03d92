//! Dense layers on plain `f32` slices for inference, with the instruction set
//! picked at run time (AVX-512, AVX2 + FMA, or portable code).
//!
//! Why by hand: the denoiser's matmuls at K = 32 are 32–160 rows of 128–640
//! columns, below the size where burn-flex splits a matmul across threads or
//! amortises its per-op cost, and the diffusion must give every row the same
//! bits whatever its batch mates. Here every output element is one sequential
//! fused multiply-add chain over the input index, starting at 0, then the bias:
//! the same arithmetic for a row alone or in any position of a register tile,
//! so a row's result never depends on the other rows (tested below, and end to
//! end by `tests/tests/isolation.rs`).
//!
//! The binary is built for baseline x86-64 (no `target-cpu`); the wide paths
//! are `#[target_feature]` functions entered only after `is_x86_feature_detected!`
//! says the CPU has them. Entering them, and their unaligned vector loads and
//! stores, are the module's only uses of `unsafe`.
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
        Self::available()[0]
    }

    /// Every path this CPU can run, best first (`Portable` always last);
    /// detected once per process.
    pub fn available() -> &'static [Isa] {
        static AVAILABLE: std::sync::OnceLock<Vec<Isa>> = std::sync::OnceLock::new();
        AVAILABLE.get_or_init(|| {
            let mut v = Vec::new();
            #[cfg(target_arch = "x86_64")]
            {
                use std::arch::is_x86_feature_detected as has;
                let avx2_fma = has!("avx2") && has!("fma");
                if avx2_fma && has!("avx512f") && has!("avx512vl") {
                    v.push(Isa::Avx512);
                }
                if avx2_fma {
                    v.push(Isa::Avx2Fma);
                }
            }
            v.push(Isa::Portable);
            v
        })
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
    /// `W` and `b` cut into column panels of 32 and of 16 (zero-padded past
    /// `n`), each panel `k × width` contiguous: a tile then reads its weights
    /// sequentially instead of one cache line per input index.
    panels32: Panels,
    panels16: Panels,
}

#[derive(Debug, Clone, PartialEq)]
struct Panels {
    w: Vec<f32>,
    b: Vec<f32>,
}

impl Panels {
    fn new(k: usize, n: usize, w: &[f32], b: &[f32], width: usize) -> Panels {
        let count = n.div_ceil(width);
        let mut pw = vec![0f32; count * k * width];
        let mut pb = vec![0f32; count * width];
        for p in 0..count {
            for c in 0..width.min(n - p * width) {
                let col = p * width + c;
                pb[p * width + c] = b[col];
                for kk in 0..k {
                    pw[(p * k + kk) * width + c] = w[kk * n + col];
                }
            }
        }
        Panels { w: pw, b: pb }
    }
}

impl Dense {
    /// A layer from its weight (`k × n`, row-major) and bias (`n`).
    pub fn new(k: usize, n: usize, w: Vec<f32>, b: Vec<f32>) -> Dense {
        assert_eq!(w.len(), k * n, "dense weight is not {k}×{n}");
        assert_eq!(b.len(), n, "dense bias is not {n} long");
        let panels32 = Panels::new(k, n, &w, &b, 32);
        let panels16 = Panels::new(k, n, &w, &b, 16);
        Dense {
            k,
            n,
            w,
            b,
            panels32,
            panels16,
        }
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
            _ => dense_rows(self, x, y, relu),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
fn dense_avx512(l: &Dense, x: &[f32], y: &mut [f32], relu: bool) {
    // 8 rows × 2 vectors = 16 of the 32 zmm registers as accumulators.
    tiles(l, x, y, 8, |m, xs, ys| match m {
        8 => x86::panel512::<8>(l, xs, ys, relu),
        7 => x86::panel512::<7>(l, xs, ys, relu),
        6 => x86::panel512::<6>(l, xs, ys, relu),
        5 => x86::panel512::<5>(l, xs, ys, relu),
        4 => x86::panel512::<4>(l, xs, ys, relu),
        3 => x86::panel512::<3>(l, xs, ys, relu),
        2 => x86::panel512::<2>(l, xs, ys, relu),
        _ => x86::panel512::<1>(l, xs, ys, relu),
    })
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn dense_avx2(l: &Dense, x: &[f32], y: &mut [f32], relu: bool) {
    // 4 rows × 2 vectors = 8 of the 16 ymm registers as accumulators.
    tiles(l, x, y, 4, |m, xs, ys| match m {
        4 => x86::panel256::<4>(l, xs, ys, relu),
        3 => x86::panel256::<3>(l, xs, ys, relu),
        2 => x86::panel256::<2>(l, xs, ys, relu),
        _ => x86::panel256::<1>(l, xs, ys, relu),
    })
}

/// Rows in tiles of `mr` (the last one shorter), each handed to `tile`.
#[inline(always)]
fn tiles(l: &Dense, x: &[f32], y: &mut [f32], mr: usize, mut tile: impl FnMut(usize, &[f32], &mut [f32])) {
    let rows = x.len() / l.k.max(1);
    let mut r = 0;
    while r < rows {
        let m = (rows - r).min(mr);
        tile(m, &x[r * l.k..(r + m) * l.k], &mut y[r * l.n..(r + m) * l.n]);
        r += m;
    }
}

/// The register tiles: `M` rows × one packed panel (two vectors) held in
/// registers over the whole input index. Padded columns are computed and
/// dropped, so every real element is the same fused chain as `mul_add` in a loop.
/// Both widths come from one template, so the two paths cannot drift apart.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Dense;
    use std::arch::x86_64::*;

    macro_rules! panel_kernel {
        (
            $name:ident, $features:literal, $panels:ident, $lanes:literal,
            $zero:ident, $load:ident, $set1:ident, $fmadd:ident, $add:ident, $max:ident, $store:ident
        ) => {
            #[inline]
            #[target_feature(enable = $features)]
            pub(super) fn $name<const M: usize>(l: &Dense, x: &[f32], y: &mut [f32], relu: bool) {
                // A panel is two vectors wide.
                const W: usize = 2 * $lanes;
                let (k, n, p) = (l.k, l.n, &l.$panels);
                assert!(x.len() == M * k && y.len() == M * n && p.w.len() == n.div_ceil(W) * k * W);
                let zero = $zero();
                for panel in 0..n.div_ceil(W) {
                    let base = p.w[panel * k * W..(panel + 1) * k * W].as_ptr();
                    let mut acc = [[zero; 2]; M];
                    for kk in 0..k {
                        // SAFETY: kk < k: both vector loads lie inside this panel's k × W block.
                        let (w0, w1) = unsafe { ($load(base.add(kk * W)), $load(base.add(kk * W + $lanes))) };
                        for (r, a) in acc.iter_mut().enumerate() {
                            // SAFETY: r < M and kk < k, inside `x` (asserted M × k).
                            let xv = $set1(unsafe { *x.as_ptr().add(r * k + kk) });
                            a[0] = $fmadd(xv, w0, a[0]);
                            a[1] = $fmadd(xv, w1, a[1]);
                        }
                    }
                    let bias = &p.b[panel * W..(panel + 1) * W];
                    let cols = W.min(n - panel * W);
                    for (r, a) in acc.iter().enumerate() {
                        let mut out = [0f32; W];
                        for (h, v) in a.iter().enumerate() {
                            // SAFETY: one vector at lanes·h lies inside `bias` and `out` (both W long).
                            unsafe {
                                let mut v = $add(*v, $load(bias.as_ptr().add($lanes * h)));
                                if relu {
                                    // max(0, v) returns v when v is NaN (its second operand).
                                    v = $max(zero, v);
                                }
                                $store(out.as_mut_ptr().add($lanes * h), v);
                            }
                        }
                        y[r * n + panel * W..r * n + panel * W + cols].copy_from_slice(&out[..cols]);
                    }
                }
            }
        };
    }

    panel_kernel!(
        panel512,
        "avx512f,avx512vl,avx2,fma",
        panels32,
        16,
        _mm512_setzero_ps,
        _mm512_loadu_ps,
        _mm512_set1_ps,
        _mm512_fmadd_ps,
        _mm512_add_ps,
        _mm512_max_ps,
        _mm512_storeu_ps
    );
    panel_kernel!(
        panel256,
        "avx2,fma",
        panels16,
        8,
        _mm256_setzero_ps,
        _mm256_loadu_ps,
        _mm256_set1_ps,
        _mm256_fmadd_ps,
        _mm256_add_ps,
        _mm256_max_ps,
        _mm256_storeu_ps
    );
}

/// The portable path: a plain multiply-add chain per element (no FMA: the
/// baseline x86-64 target has none, and `mul_add` would call libm).
fn dense_rows(l: &Dense, x: &[f32], y: &mut [f32], relu: bool) {
    let (k, n) = (l.k, l.n);
    for (xr, yr) in x.chunks_exact(k).zip(y.chunks_exact_mut(n)) {
        let mut acc = vec![0f32; n];
        for (kk, &xv) in xr.iter().enumerate() {
            for (a, &wv) in acc.iter_mut().zip(&l.w[kk * n..(kk + 1) * n]) {
                *a += xv * wv;
            }
        }
        for ((o, a), &bv) in yr.iter_mut().zip(&acc).zip(&l.b) {
            *o = finish(*a, bv, relu);
        }
    }
}

#[inline(always)]
fn finish(acc: f32, bias: f32, relu: bool) -> f32 {
    let v = acc + bias;
    if relu && v < 0.0 { 0.0 } else { v }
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
            (17, 48, 6),
            (5, 24, 5),
        ] {
            let l = layer(k, n, 1);
            let x = input(rows, k, 2);
            let want = reference(&l, &x, rows);
            for &isa in Isa::available() {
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
        let isas = Isa::available();
        let mut full = vec![0f32; 11 * 300];
        l.forward(isas[0], &x, 11, &mut full, true);
        for isa in isas.iter().copied().filter(|i| *i != Isa::Portable) {
            let mut y = vec![0f32; 11 * 300];
            l.forward(isa, &x, 11, &mut y, true);
            assert_eq!(y, full, "{isa:?} differs from {:?}", isas[0]);
        }
        for &isa in isas {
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
        for &isa in Isa::available() {
            let mut y = vec![0f32; 6];
            l.forward(isa, &[2.0, f32::NAN], 2, &mut y, true);
            assert_eq!(&y[..3], &[2.0, 0.0, 2.0]);
            assert!(y[3..].iter().all(|v| v.is_nan()), "{isa:?}: {y:?}");
        }
    }
}
