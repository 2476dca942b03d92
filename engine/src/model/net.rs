//! The LHGD denoiser (paper §V-A, DESIGN §5) as burn modules.
//!
//! Five tokens of width `d_model` — mug shape, rack shape, instruction, noisy
//! pose, timestep — are fused by one Agent Attention block (agents attend to
//! the tokens, then the tokens attend to the agents) and an MLP head maps the
//! flattened tokens to the 2×3 output (ε_t, ε_R) — or, for the regression
//! baseline, to a pose directly.
//!
//! The first three tokens are constant per request; [`Denoiser::step`] takes
//! them precomputed, so a diffusion step runs only the pose/time encoders, the
//! attention and the head.

use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{relu, softmax};

/// All sizes of the network (saved in `config.json`).
#[derive(Config, Debug, PartialEq)]
pub struct DenoiserConfig {
    /// Points of the mug cloud (mug frame).
    #[config(default = 512)]
    pub mug_points: usize,
    /// Points of the rack cloud (rack frame).
    #[config(default = 512)]
    pub rack_points: usize,
    /// PointNet hidden widths; the last is the embedding width.
    #[config(default = "[64, 128, 128]")]
    pub pointnet: [usize; 3],
    /// Token width.
    #[config(default = 128)]
    pub d_model: usize,
    /// Agent tokens of the attention block.
    #[config(default = 4)]
    pub agents: usize,
    /// Sinusoidal timestep features.
    #[config(default = 64)]
    pub time_features: usize,
    /// Width of the instruction embedding (the encoder's).
    #[config(default = 384)]
    pub language_dim: usize,
    /// Hidden width of the head.
    #[config(default = 256)]
    pub head_hidden: usize,
}

/// Shared per-point MLP + max pool.
#[derive(Module, Debug)]
pub struct PointNet {
    l1: Linear,
    l2: Linear,
    l3: Linear,
}

impl PointNet {
    fn new(widths: [usize; 3], device: &Device) -> PointNet {
        PointNet {
            l1: LinearConfig::new(3, widths[0]).init(device),
            l2: LinearConfig::new(widths[0], widths[1]).init(device),
            l3: LinearConfig::new(widths[1], widths[2]).init(device),
        }
    }

    /// `[B, N, 3]` → `[B, widths[2]]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<2> {
        let x = relu(self.l1.forward(x));
        let x = relu(self.l2.forward(x));
        let x = self.l3.forward(x);
        x.max_dim(1).squeeze_dim::<2>(1)
    }
}

/// Two-layer MLP with a ReLU between.
#[derive(Module, Debug)]
pub struct Mlp {
    pub(crate) a: Linear,
    pub(crate) b: Linear,
}

impl Mlp {
    fn new(d_in: usize, hidden: usize, d_out: usize, device: &Device) -> Mlp {
        Mlp {
            a: LinearConfig::new(d_in, hidden).init(device),
            b: LinearConfig::new(hidden, d_out).init(device),
        }
    }

    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        self.b.forward(relu(self.a.forward(x)))
    }
}

/// Agent Attention (Han et al. 2024): `agents` learned queries pool the tokens,
/// then every token reads the pooled agents. Cost is linear in the tokens.
#[derive(Module, Debug)]
pub struct AgentAttention {
    pub(crate) agents: burn::module::Param<Tensor<2>>,
    pub(crate) q_agent: Linear,
    pub(crate) k_token: Linear,
    pub(crate) v_token: Linear,
    pub(crate) q_token: Linear,
    pub(crate) k_agent: Linear,
    pub(crate) v_agent: Linear,
    pub(crate) out: Linear,
    pub(crate) norm1: LayerNorm,
    pub(crate) norm2: LayerNorm,
    pub(crate) mlp: Mlp,
}

impl AgentAttention {
    fn new(d: usize, agents: usize, device: &Device) -> AgentAttention {
        let lin = || LinearConfig::new(d, d).init(device);
        AgentAttention {
            agents: burn::module::Param::from_tensor(Tensor::random(
                [agents, d],
                burn::tensor::Distribution::Normal(0.0, 0.02),
                device,
            )),
            q_agent: lin(),
            k_token: lin(),
            v_token: lin(),
            q_token: lin(),
            k_agent: lin(),
            v_agent: lin(),
            out: lin(),
            norm1: LayerNormConfig::new(d).init(device),
            norm2: LayerNormConfig::new(d).init(device),
            mlp: Mlp::new(d, 2 * d, d, device),
        }
    }

    /// `[B, T, d]` → `[B, T, d]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let [b, _, d] = x.dims();
        let scale = 1.0 / (d as f64).sqrt();
        let h = self.norm1.forward(x.clone());
        let agents = self.agents.val().unsqueeze_dim::<3>(0).expand([b as i64, -1, -1]);
        // Agents attend to the tokens.
        let qa = self.q_agent.forward(agents);
        let k = self.k_token.forward(h.clone());
        let v = self.v_token.forward(h.clone());
        let pooled = softmax(qa.matmul(k.swap_dims(1, 2)) * scale, 2).matmul(v);
        // Tokens attend to the agents.
        let q = self.q_token.forward(h);
        let ka = self.k_agent.forward(pooled.clone());
        let va = self.v_agent.forward(pooled);
        let y = softmax(q.matmul(ka.swap_dims(1, 2)) * scale, 2).matmul(va);
        let x = x + self.out.forward(y);
        let h = self.norm2.forward(x.clone());
        x + self.mlp.forward(h)
    }
}

/// The denoiser: encoders, attention, head.
#[derive(Module, Debug)]
pub struct Denoiser {
    pub(crate) mug: PointNet,
    pub(crate) rack: PointNet,
    pub(crate) mug_proj: Linear,
    pub(crate) rack_proj: Linear,
    pub(crate) language: Linear,
    pub(crate) pose: Mlp,
    pub(crate) time: Mlp,
    pub(crate) attention: AgentAttention,
    pub(crate) head: Mlp,
    pub(crate) time_features: usize,
    pub(crate) d_model: usize,
}

impl DenoiserConfig {
    pub fn init(&self, device: &Device) -> Denoiser {
        let d = self.d_model;
        let e = self.pointnet[2];
        Denoiser {
            mug: PointNet::new(self.pointnet, device),
            rack: PointNet::new(self.pointnet, device),
            mug_proj: LinearConfig::new(e, d).init(device),
            rack_proj: LinearConfig::new(e, d).init(device),
            language: LinearConfig::new(self.language_dim, d).init(device),
            pose: Mlp::new(9, d, d, device),
            time: Mlp::new(self.time_features, d, d, device),
            attention: AgentAttention::new(d, self.agents, device),
            head: Mlp::new(5 * d, self.head_hidden, 6, device),
            time_features: self.time_features,
            d_model: d,
        }
    }
}

/// Frequencies of the sinusoidal timestep features.
fn time_frequencies(features: usize) -> Vec<f32> {
    let half = features / 2;
    (0..half)
        .map(|i| (-(10_000f32.ln()) * i as f32 / half as f32).exp())
        .collect()
}

/// Sinusoidal features of (normalised) timesteps: `[B]` → `[B, F]`.
pub fn timestep_features(t: Tensor<1>, features: usize) -> Tensor<2> {
    let device = t.device();
    let freqs = time_frequencies(features);
    let freqs = Tensor::<1>::from_floats(freqs.as_slice(), &device).unsqueeze_dim::<2>(0);
    // Timesteps scaled to [0, 1000] as in DDPM, whatever T.
    let arg = t.unsqueeze_dim::<2>(1) * 1000.0 * freqs;
    Tensor::cat(vec![arg.clone().sin(), arg.cos()], 1)
}

/// [`timestep_features`] of one timestep, on plain floats (the inference path).
pub fn timestep_features_f32(t: f32, features: usize) -> Vec<f32> {
    let arg: Vec<f32> = time_frequencies(features)
        .iter()
        .map(|f| t * 1000.0 * f)
        .collect();
    arg.iter()
        .map(|a| a.sin())
        .chain(arg.iter().map(|a| a.cos()))
        .collect()
}

impl Denoiser {
    /// Rack clouds alone → rack token `[R, d]` (cached per rack at load time).
    pub fn rack_token(&self, rack: Tensor<3>) -> Tensor<2> {
        self.rack_proj.forward(self.rack.forward(rack))
    }

    /// Mug clouds and instruction embeddings → `[R, d]` each.
    pub fn mug_and_language_tokens(&self, mug: Tensor<3>, language: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        (
            self.mug_proj.forward(self.mug.forward(mug)),
            self.language.forward(language),
        )
    }

    /// One denoising evaluation for `B` candidates.
    ///
    /// - `context`: `[B, 3, d]` (each candidate's request tokens, gathered)
    /// - `pose`: `[B, 9]` — normalised translation + 6-D rotation features
    /// - `t`: `[B]` — timestep ÷ T
    ///
    /// Returns `[B, 6]`: (ε_t, ε_R) or (x̂₀, log R̂₀) by the prediction type.
    pub fn step(&self, context: Tensor<3>, pose: Tensor<2>, t: Tensor<1>) -> Tensor<2> {
        let [b, _, _] = context.dims();
        let p = self.pose.forward(pose).unsqueeze_dim::<3>(1);
        let tt = self
            .time
            .forward(timestep_features(t, self.time_features))
            .unsqueeze_dim::<3>(1);
        let tokens = Tensor::cat(vec![context, p, tt], 1);
        let fused = self.attention.forward(tokens);
        self.head.forward(fused.reshape([b, 5 * self.d_model]))
    }
}
