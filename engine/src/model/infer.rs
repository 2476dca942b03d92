//! The denoiser's diffusion step for inference: the burn network of [`super::net`]
//! with every constant hoisted out of the step loop and the attention's linear
//! maps folded, on plain slices through [`super::kernel`].
//!
//! What is computed once, and when (issue #15):
//! - at load: the agents' queries `q_agent(agents)`, and the products of
//!   consecutive linear maps (`W_v·W_ka`, `W_v·W_va·W_o`, `W_k·q_aᵀ`, in f64);
//! - per request: the mug, rack and instruction tokens' layer norm, queries,
//!   keys, values, their agent scores and their values pushed through `W_ka`
//!   and `W_va·W_o` ([`TokenTable`]);
//! - per step index: the same for the timestep token (one row, shared by all
//!   rows; the sampler builds one table per step of its schedule at load);
//! - per candidate and step: the pose MLP, one projection of the pose token
//!   (128 → 3·128 + agents), the 4 × 5 attention mixing, the token MLP and the head.
//!
//! Exactness: `pooled·W = Σ_j w_j (v_j·W)` because the softmax weights sum to
//! one, so the folding changes the result only by rounding; the tests check the
//! folded step against burn's `Denoiser::step` on the shipped weights. Every
//! operation is row-wise, so a row's output does not depend on its batch mates.

use burn::nn::Linear;
use burn::prelude::*;

use super::kernel::{Dense, Isa};
use super::net::{Denoiser, timestep_features_f32};

/// burn's `LayerNormConfig` default, which the network uses.
const LN_EPS: f64 = 1e-5;

/// Tokens of the five: mug, rack, instruction (per request), pose (per row), time (per step).
const TOKENS: usize = 5;
const POSE_TOKEN: usize = 3;

#[derive(Debug, Clone)]
struct Norm {
    gamma: Vec<f32>,
    beta: Vec<f32>,
}

impl Norm {
    fn from(ln: &burn::nn::LayerNorm) -> Norm {
        let d = ln.gamma.val().dims()[0];
        Norm {
            gamma: values(ln.gamma.val()),
            beta: ln.beta.as_ref().map_or(vec![0.0; d], |b| values(b.val())),
        }
    }

    /// Layer norm of each `d`-wide row of `x` into `y`.
    fn forward(&self, x: &[f32], y: &mut [f32]) {
        let d = self.gamma.len();
        for (xr, yr) in x.chunks_exact(d).zip(y.chunks_exact_mut(d)) {
            let mean = sum(xr, 0.0, false) / d as f32;
            let var = sum(xr, mean, true) / d as f32;
            let inv = 1.0 / (var + LN_EPS as f32).sqrt();
            for i in 0..d {
                yr[i] = (xr[i] - mean) * inv * self.gamma[i] + self.beta[i];
            }
        }
    }
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .expect("f32 weights")
}

/// A burn `Linear` as (weight `[k][n]` in f64, bias in f64).
fn linear64(l: &Linear) -> (usize, usize, Vec<f64>, Vec<f64>) {
    let [k, n] = l.weight.val().dims();
    let w = values(l.weight.val()).into_iter().map(f64::from).collect();
    let b = l.bias.as_ref().map_or(vec![0.0; n], |b| {
        values(b.val()).into_iter().map(f64::from).collect()
    });
    (k, n, w, b)
}

fn dense(l: &Linear) -> Dense {
    let (k, n, w, b) = linear64(l);
    Dense::new(k, n, to32(&w), to32(&b))
}

fn to32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// `a [r×k] · b [k×n]` in f64.
fn matmul64(a: &[f64], r: usize, k: usize, b: &[f64], n: usize) -> Vec<f64> {
    let mut y = vec![0.0; r * n];
    for i in 0..r {
        for kk in 0..k {
            let av = a[i * k + kk];
            for j in 0..n {
                y[i * n + j] += av * b[kk * n + j];
            }
        }
    }
    y
}

/// Constant tokens, everything the step needs of them: the token itself (the
/// residual), its query, its agent scores (already scaled), and its value
/// through `W_ka` and `W_va·W_o` (biases added at mixing time).
#[derive(Debug, Clone, PartialEq)]
pub struct TokenTable {
    pub count: usize,
    x: Vec<f32>,
    q: Vec<f32>,
    /// `[agents][count]`.
    scores: Vec<f32>,
    ka: Vec<f32>,
    vo: Vec<f32>,
}

impl TokenTable {
    /// The constant tokens themselves, `count × d` row-major.
    pub fn tokens(&self) -> &[f32] {
        &self.x
    }
}

/// The folded network, ready for [`InferenceNet::step`].
#[derive(Debug, Clone)]
pub struct InferenceNet {
    pub isa: Isa,
    d: usize,
    agents: usize,
    time_features: usize,
    scale: f32,
    pose_a: Dense,
    pose_b: Dense,
    time_a: Dense,
    time_b: Dense,
    ln1: Norm,
    ln2: Norm,
    /// Constant tokens: `h → [q | k | v]`.
    token_qkv: Dense,
    /// `[agents][d]`: the agents' queries.
    q_agents: Vec<f32>,
    /// `v → v·W_ka` and `v → v·W_va·W_o` (no bias).
    ka: Dense,
    vo: Dense,
    /// Pose token: `h → [q | v·W_ka | v·W_va·W_o | scores]` with all biases.
    pose_proj: Dense,
    bias_ka: Vec<f32>,
    bias_vo: Vec<f32>,
    bias_out: Vec<f32>,
    mlp_a: Dense,
    mlp_b: Dense,
    head_a: Dense,
    head_b: Dense,
}

/// Work buffers of one chain of rows, reused across steps.
#[derive(Debug, Default)]
pub struct Scratch {
    hidden: Vec<f32>,
    pose: Vec<f32>,
    normed: Vec<f32>,
    proj: Vec<f32>,
    tokens: Vec<f32>,
    tokens_normed: Vec<f32>,
    mlp_hidden: Vec<f32>,
    mlp_out: Vec<f32>,
    head_hidden: Vec<f32>,
}

fn sized(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    v.resize(n, 0.0);
    &mut v[..n]
}

fn softmax_in_place(v: &mut [f32]) {
    let m = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut s = 0.0;
    for x in v.iter_mut() {
        *x = (*x - m).exp();
        s += *x;
    }
    for x in v.iter_mut() {
        *x /= s;
    }
}

/// Lanes of the partial sums in [`dot`] and [`sum`]: independent chains the
/// compiler can keep in one vector register, where a single running sum would
/// be one long chain of dependent additions.
const LANES: usize = 16;

fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; LANES];
    let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..LANES {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Σ aᵢ, or Σ (aᵢ − mean)² when `squared`.
fn sum(a: &[f32], mean: f32, squared: bool) -> f32 {
    let term = |v: f32| if squared { (v - mean) * (v - mean) } else { v };
    let mut acc = [0f32; LANES];
    let c = a.chunks_exact(LANES);
    let tail: f32 = c.remainder().iter().map(|&v| term(v)).sum();
    for x in c {
        for i in 0..LANES {
            acc[i] += term(x[i]);
        }
    }
    acc.iter().sum::<f32>() + tail
}

impl InferenceNet {
    /// Fold a trained network, with the fastest kernel path this CPU has.
    pub fn new(net: &Denoiser) -> InferenceNet {
        Self::with_isa(net, Isa::detect())
    }

    /// Fold a trained network for a given kernel path (tests compare paths).
    pub fn with_isa(net: &Denoiser, isa: Isa) -> InferenceNet {
        let at = &net.attention;
        let d = net.d_model;
        let agents_raw: Vec<f64> = values(at.agents.val()).into_iter().map(f64::from).collect();
        let agents = agents_raw.len() / d;
        let scale = 1.0 / (d as f64).sqrt();
        let (_, _, wqa, bqa) = linear64(&at.q_agent);
        let mut qa = matmul64(&agents_raw, agents, d, &wqa, d);
        for a in 0..agents {
            for j in 0..d {
                qa[a * d + j] += bqa[j];
            }
        }
        let (_, _, wk, bk) = linear64(&at.k_token);
        let (_, _, wv, bv) = linear64(&at.v_token);
        let (_, _, wq, bq) = linear64(&at.q_token);
        let (_, _, wka, bka) = linear64(&at.k_agent);
        let (_, _, wva, bva) = linear64(&at.v_agent);
        let (_, _, wo, bo) = linear64(&at.out);
        let wvao = matmul64(&wva, d, d, &wo, d);
        // Constant tokens: [W_q | W_k | W_v].
        let mut qkv_w = vec![0.0; d * 3 * d];
        for i in 0..d {
            for j in 0..d {
                qkv_w[i * 3 * d + j] = wq[i * d + j];
                qkv_w[i * 3 * d + d + j] = wk[i * d + j];
                qkv_w[i * 3 * d + 2 * d + j] = wv[i * d + j];
            }
        }
        let qkv_b: Vec<f64> = bq.iter().chain(&bk).chain(&bv).copied().collect();
        // Pose token: [W_q | W_v·W_ka | W_v·W_va·W_o | W_k·q_aᵀ·scale].
        let wvka = matmul64(&wv, d, d, &wka, d);
        let wvvao = matmul64(&wv, d, d, &wvao, d);
        let bvka = matmul64(&bv, 1, d, &wka, d);
        let bvvao = matmul64(&bv, 1, d, &wvao, d);
        let width = 3 * d + agents;
        let mut pw = vec![0.0; d * width];
        for i in 0..d {
            let row = &mut pw[i * width..(i + 1) * width];
            for j in 0..d {
                row[j] = wq[i * d + j];
                row[d + j] = wvka[i * d + j];
                row[2 * d + j] = wvvao[i * d + j];
            }
            for a in 0..agents {
                row[3 * d + a] = scale * (0..d).map(|o| wk[i * d + o] * qa[a * d + o]).sum::<f64>();
            }
        }
        let mut pb: Vec<f64> = bq.iter().chain(&bvka).chain(&bvvao).copied().collect();
        for a in 0..agents {
            pb.push(scale * (0..d).map(|o| bk[o] * qa[a * d + o]).sum::<f64>());
        }
        InferenceNet {
            isa,
            d,
            agents,
            time_features: net.time_features,
            scale: scale as f32,
            pose_a: dense(&net.pose.a),
            pose_b: dense(&net.pose.b),
            time_a: dense(&net.time.a),
            time_b: dense(&net.time.b),
            ln1: Norm::from(&at.norm1),
            ln2: Norm::from(&at.norm2),
            token_qkv: Dense::new(d, 3 * d, to32(&qkv_w), to32(&qkv_b)),
            q_agents: to32(&qa),
            ka: Dense::new(d, d, to32(&wka), vec![0.0; d]),
            vo: Dense::new(d, d, to32(&wvao), vec![0.0; d]),
            pose_proj: Dense::new(d, width, to32(&pw), to32(&pb)),
            bias_ka: to32(&bka),
            bias_vo: to32(&matmul64(&bva, 1, d, &wo, d)),
            bias_out: to32(&bo),
            mlp_a: dense(&at.mlp.a),
            mlp_b: dense(&at.mlp.b),
            head_a: dense(&net.head.a),
            head_b: dense(&net.head.b),
        }
    }

    /// Token width.
    pub fn d_model(&self) -> usize {
        self.d
    }

    /// The table of `count` constant tokens `x` (`count × d`, row-major).
    pub fn token_table(&self, x: &[f32]) -> TokenTable {
        let d = self.d;
        let count = x.len() / d;
        let mut h = vec![0.0; count * d];
        self.ln1.forward(x, &mut h);
        let mut qkv = vec![0.0; count * 3 * d];
        self.token_qkv.forward(self.isa, &h, count, &mut qkv, false);
        let (mut q, mut v) = (vec![0.0; count * d], vec![0.0; count * d]);
        let mut scores = vec![0.0; self.agents * count];
        for j in 0..count {
            let row = &qkv[j * 3 * d..(j + 1) * 3 * d];
            q[j * d..(j + 1) * d].copy_from_slice(&row[..d]);
            v[j * d..(j + 1) * d].copy_from_slice(&row[2 * d..]);
            for a in 0..self.agents {
                scores[a * count + j] = dot(&self.q_agents[a * d..(a + 1) * d], &row[d..2 * d]) * self.scale;
            }
        }
        let (mut ka, mut vo) = (vec![0.0; count * d], vec![0.0; count * d]);
        self.ka.forward(self.isa, &v, count, &mut ka, false);
        self.vo.forward(self.isa, &v, count, &mut vo, false);
        TokenTable {
            count,
            x: x.to_vec(),
            q,
            scores,
            ka,
            vo,
        }
    }

    /// The timestep token's table for `t` = timestep ÷ T.
    pub fn time_table(&self, t: f32) -> TokenTable {
        let f = timestep_features_f32(t, self.time_features);
        let mut hidden = vec![0.0; self.d];
        self.time_a.forward(self.isa, &f, 1, &mut hidden, true);
        let mut token = vec![0.0; self.d];
        self.time_b.forward(self.isa, &hidden, 1, &mut token, false);
        self.token_table(&token)
    }

    /// One denoiser evaluation for `contexts.len()` rows: row `r` has the
    /// request tokens `contexts[r]` (3 tokens), the pose features
    /// `pose[9r..9r+9]`, and every row shares the timestep table `time`.
    /// Writes `[rows × 6]` into `out`: (ε_t, ε_R) or (x̂₀, log R̂₀).
    pub fn step(
        &self,
        contexts: &[&TokenTable],
        pose: &[f32],
        time: &TokenTable,
        out: &mut [f32],
        s: &mut Scratch,
    ) {
        let (d, rows, isa) = (self.d, contexts.len(), self.isa);
        let width = self.pose_proj.n;
        let hidden = sized(&mut s.hidden, rows * d);
        self.pose_a.forward(isa, pose, rows, hidden, true);
        let p = sized(&mut s.pose, rows * d);
        self.pose_b.forward(isa, hidden, rows, p, false);
        let normed = sized(&mut s.normed, rows * d);
        self.ln1.forward(p, normed);
        let proj = sized(&mut s.proj, rows * width);
        self.pose_proj.forward(isa, normed, rows, proj, false);
        let tokens = sized(&mut s.tokens, rows * TOKENS * d);
        let (a_n, mut ka, mut vo) = (
            self.agents,
            vec![0f32; self.agents * d],
            vec![0f32; self.agents * d],
        );
        let mut w = vec![0f32; TOKENS];
        let mut r_a = vec![0f32; a_n];
        for r in 0..rows {
            let (c, pr) = (contexts[r], &proj[r * width..(r + 1) * width]);
            let (q3, ka3, vo3, s3) = (&pr[..d], &pr[d..2 * d], &pr[2 * d..3 * d], &pr[3 * d..]);
            // Which table holds token j, and its row there.
            let token = |j: usize| -> (&TokenTable, usize) {
                match j {
                    0..=2 => (c, j),
                    _ => (time, 0),
                }
            };
            // Agents attend to the five tokens.
            for a in 0..a_n {
                for (j, wj) in w.iter_mut().enumerate() {
                    *wj = if j == POSE_TOKEN {
                        s3[a]
                    } else {
                        let (t, i) = token(j);
                        t.scores[a * t.count + i]
                    };
                }
                softmax_in_place(&mut w);
                let (kr, vr) = (&mut ka[a * d..(a + 1) * d], &mut vo[a * d..(a + 1) * d]);
                kr.copy_from_slice(&self.bias_ka);
                vr.copy_from_slice(&self.bias_vo);
                for (j, &wj) in w.iter().enumerate() {
                    let (ks, vs) = if j == POSE_TOKEN {
                        (ka3, vo3)
                    } else {
                        let (t, i) = token(j);
                        (&t.ka[i * d..(i + 1) * d], &t.vo[i * d..(i + 1) * d])
                    };
                    for e in 0..d {
                        kr[e] += wj * ks[e];
                        vr[e] += wj * vs[e];
                    }
                }
            }
            // Tokens attend to the agents; residual.
            for j in 0..TOKENS {
                let (q, x) = if j == POSE_TOKEN {
                    (q3, &p[r * d..(r + 1) * d])
                } else {
                    let (t, i) = token(j);
                    (&t.q[i * d..(i + 1) * d], &t.x[i * d..(i + 1) * d])
                };
                for (a, ra) in r_a.iter_mut().enumerate() {
                    *ra = dot(q, &ka[a * d..(a + 1) * d]) * self.scale;
                }
                softmax_in_place(&mut r_a);
                // Per element y = bias + Σ_a r_a·vo[a] (agents in order), then
                // x + y: the loops run element-innermost so that they
                // vectorise, each element's operations in the same order.
                let dst = &mut tokens[(r * TOKENS + j) * d..(r * TOKENS + j + 1) * d];
                dst.copy_from_slice(&self.bias_out);
                for (&ra, va) in r_a.iter().zip(vo.chunks_exact(d)) {
                    for (y, &v) in dst.iter_mut().zip(va) {
                        *y += ra * v;
                    }
                }
                for (y, &xe) in dst.iter_mut().zip(x) {
                    *y += xe; // x + y: addition commutes bit for bit
                }
            }
        }
        let n_tok = rows * TOKENS;
        let tn = sized(&mut s.tokens_normed, n_tok * d);
        self.ln2.forward(tokens, tn);
        let mh = sized(&mut s.mlp_hidden, n_tok * self.mlp_a.n);
        self.mlp_a.forward(isa, tn, n_tok, mh, true);
        let mo = sized(&mut s.mlp_out, n_tok * d);
        self.mlp_b.forward(isa, mh, n_tok, mo, false);
        for (t, m) in tokens.iter_mut().zip(mo.iter()) {
            *t += m;
        }
        let hh = sized(&mut s.head_hidden, rows * self.head_a.n);
        self.head_a.forward(isa, tokens, rows, hh, true);
        self.head_b.forward(isa, hh, rows, out, false);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::DenoiserConfig;

    /// The folded step equals burn's step to rounding, on every kernel path,
    /// with random weights (the shipped weights are checked in `tests/tests/model.rs`).
    #[test]
    fn the_folded_step_matches_burn() {
        let device = Device::flex();
        let net = DenoiserConfig::new().init(&device);
        let d = 128;
        let rows = 6;
        let ctx = Tensor::<3>::random(
            [rows, 3, d],
            burn::tensor::Distribution::Normal(0.0, 1.0),
            &device,
        );
        let pose = Tensor::<2>::random([rows, 9], burn::tensor::Distribution::Normal(0.0, 1.0), &device);
        let t = 0.37f32;
        let want = values(net.step(ctx.clone(), pose.clone(), Tensor::<1>::full([rows], t, &device)));
        let ctx_v = values(ctx);
        let pose_v = values(pose);
        for &isa in Isa::available() {
            let fast = InferenceNet::with_isa(&net, isa);
            let tables: Vec<TokenTable> = (0..rows)
                .map(|r| fast.token_table(&ctx_v[r * 3 * d..(r + 1) * 3 * d]))
                .collect();
            let refs: Vec<&TokenTable> = tables.iter().collect();
            let mut out = vec![0f32; rows * 6];
            fast.step(
                &refs,
                &pose_v,
                &fast.time_table(t),
                &mut out,
                &mut Scratch::default(),
            );
            let worst = out
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0f32, f32::max);
            let size = want.iter().map(|v| v.abs()).fold(0f32, f32::max);
            assert!(
                worst <= 1e-5 * size.max(1.0),
                "{isa:?}: max |Δ| {worst} (outputs up to {size})"
            );
        }
    }
}
