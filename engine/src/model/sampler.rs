//! Batched reverse diffusion that exploits the network's structure (DESIGN §5):
//! rack tokens are computed once per rack at load, mug and instruction tokens
//! (and everything the attention needs of them) once per request, and the
//! step loop runs the folded network of [`super::infer`] over all candidates of
//! all requests, split into one chain per rayon thread.
//!
//! Every candidate has its own RNG stream (the request's seed, stream = the
//! candidate's index) and every operation of a step is row-wise, so a
//! candidate's pose depends neither on its batch mates nor on how the rows are
//! split across threads — bit for bit (`tests/tests/isolation.rs`, `tests/tests/model.rs`).

use std::collections::HashMap;

use burn::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::geometry::{Pose, Vec3, pose, so3_exp};
use crate::model::hook_frame::hook_frame;
use crate::model::infer::{InferenceNet, Scratch, TokenTable};
use crate::model::{
    Conditioning, Denoiser, ModelError, ModelKind, TrainedConfig, cloud_tensor, resample, state_features,
};
use crate::scene::Rack;
use crate::schedule::{HybridScheduler, Noise};

/// One request, ready to sample: its three context tokens and candidate count.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// What the attention needs of the mug, rack and language tokens, computed once.
    tokens: TokenTable,
    pub candidates: usize,
    /// Seed of this request's sampling streams (one stream per candidate).
    pub seed: u64,
    /// Stream of the first candidate: a request split over several hooks
    /// ("any hook" with a rack-general model) is several `Prepared`s whose
    /// candidates keep the streams they would have as one request.
    pub first_stream: u64,
}

impl Prepared {
    /// The three context tokens, `[3 × d]` row-major: mug, rack, language.
    pub fn context(&self) -> &[f32] {
        self.tokens.tokens()
    }

    /// The folded form of [`Prepared::context`] that the step reads.
    pub fn tokens(&self) -> &TokenTable {
        &self.tokens
    }
}

/// A loaded model with its scheduler and cached rack tokens.
pub struct Sampler {
    pub config: TrainedConfig,
    /// The trained burn network: the encoders run on it; its step is the
    /// reference the folded network is tested against.
    pub model: Denoiser,
    /// The folded step the reverse diffusion runs.
    pub fast: InferenceNet,
    scheduler: HybridScheduler,
    /// The timestep token's table for each reverse step of `scheduler`
    /// (a function of the step index and the weights only: built at load).
    time_tables: Vec<TokenTable>,
    /// The same at t = 0, the regression baseline's one evaluation.
    time_zero: TokenTable,
    device: Device,
    rack_tokens: HashMap<String, Vec<f32>>,
}

/// Fewest real points a mug cloud must have.
pub const MIN_MUG_POINTS: usize = lhgd_shared::limits::MIN_POINTS;

impl Sampler {
    /// Build from loaded weights; encodes each rack's cloud once.
    pub fn new(
        config: TrainedConfig,
        model: Denoiser,
        racks: &[&Rack],
        device: &Device,
    ) -> Result<Sampler, ModelError> {
        let scheduler = HybridScheduler::new(config.scheduler.clone())?;
        let fast = InferenceNet::new(&model);
        let t_max = scheduler.schedule().len() as f32;
        let time_tables = scheduler
            .timesteps()
            .iter()
            .map(|&t| fast.time_table(t as f32 / t_max))
            .collect();
        let time_zero = fast.time_table(0.0);
        let mut s = Sampler {
            config,
            model,
            fast,
            scheduler,
            time_tables,
            time_zero,
            device: device.clone(),
            rack_tokens: HashMap::new(),
        };
        for r in racks {
            s.add_rack(r);
        }
        Ok(s)
    }

    /// The rack cloud the model saw in training (seeded surface sample).
    pub fn rack_cloud(config: &TrainedConfig, rack: &Rack) -> Vec<Vec3> {
        let mut rng = ChaCha8Rng::seed_from_u64(config.rack_cloud_seed);
        rack.sample_cloud(config.net.rack_points, &mut rng)
    }

    /// The rack clouds the model reads, with the key of each: the rack's
    /// cloud in its frame (sentence conditioning), or the same cloud in the
    /// frame of each of its hooks (hook conditioning).
    pub fn rack_clouds(config: &TrainedConfig, rack: &Rack) -> Vec<(String, Vec<Vec3>)> {
        let cloud = Self::rack_cloud(config, rack);
        match config.conditioning {
            Conditioning::Sentence => vec![(rack.meta.id.clone(), cloud)],
            Conditioning::Hook => rack
                .hooks
                .iter()
                .enumerate()
                .map(|(h, hook)| {
                    let f = hook_frame(hook);
                    let local = cloud.iter().map(|&p| f.inverse_transform_point(p)).collect();
                    (Self::rack_key(&rack.meta.id, Some(h)), local)
                })
                .collect(),
        }
    }

    /// The cache key of a rack's token: the rack, or one of its hooks.
    pub fn rack_key(rack: &str, hook: Option<usize>) -> String {
        match hook {
            None => rack.to_string(),
            Some(h) => format!("{rack}#{h}"),
        }
    }

    /// Encode and cache one rack (every hook's view of it, for hook conditioning).
    pub fn add_rack(&mut self, rack: &Rack) {
        for (key, cloud) in Self::rack_clouds(&self.config, rack) {
            let token = self.model.rack_token(cloud_tensor(&[cloud], &self.device));
            let token = token.into_data().try_to_vec::<f32>().expect("f32 rack token");
            self.rack_tokens.insert(key, token);
        }
    }

    /// The reverse-diffusion scheduler (fixed at load: the time tables follow it).
    pub fn scheduler(&self) -> &HybridScheduler {
        &self.scheduler
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Encode a request: the mug cloud in the mug frame (resampled to the
    /// model's size), the rack's key ([`Sampler::rack_key`]), the conditioning
    /// vector (the instruction embedding, or the hook's descriptor).
    pub fn prepare(
        &self,
        mug_cloud: &[Vec3],
        rack: &str,
        language: &[f32],
        candidates: usize,
        seed: u64,
    ) -> Result<Prepared, ModelError> {
        let rack_token = self
            .rack_tokens
            .get(rack)
            .ok_or_else(|| ModelError::UnknownRack(rack.into()))?;
        if language.len() != self.config.net.language_dim {
            return Err(ModelError::EmbeddingSize {
                found: language.len(),
                expected: self.config.net.language_dim,
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_c10d);
        let cloud = resample(mug_cloud, self.config.net.mug_points, MIN_MUG_POINTS, &mut rng)?;
        let lang = Tensor::<1>::from_floats(language, &self.device).unsqueeze_dim::<2>(0);
        let (m, l) = self
            .model
            .mug_and_language_tokens(cloud_tensor(&[cloud], &self.device), lang);
        let context = Tensor::cat(vec![m, l], 0);
        let values: Vec<f32> =
            context
                .into_data()
                .try_to_vec::<f32>()
                .map_err(|_| ModelError::NonFiniteOutput {
                    stage: "context tokens",
                })?;
        let d = self.fast.d_model();
        let context: Vec<f32> = values[..d]
            .iter()
            .chain(rack_token)
            .chain(&values[d..])
            .copied()
            .collect();
        // Checked here so that a request whose cloud overflows the encoder
        // never enters the shared diffusion batch.
        if context.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::NonFiniteOutput {
                stage: "context tokens",
            });
        }
        Ok(Prepared {
            tokens: self.fast.token_table(&context),
            candidates,
            seed,
            first_stream: 0,
        })
    }

    /// Sample goal poses (mug frame in rack frame, metres) for every request:
    /// one batched network call per step over all candidates.
    ///
    /// A request whose rows turn non-finite fails alone (the inner `Err`);
    /// its batch mates' rows are computed exactly as without it, since every
    /// operation of a step is row-wise and every request has its own RNG
    /// stream. The outer `Err` is a failure of the batch itself (a bug).
    pub fn sample(&self, requests: &[Prepared]) -> Result<Vec<Result<Vec<Pose>, ModelError>>, ModelError> {
        // (request, candidate) of every row.
        let rows: Vec<(usize, usize)> = requests
            .iter()
            .enumerate()
            .flat_map(|(i, r)| (0..r.candidates).map(move |c| (i, c)))
            .collect();
        if rows.is_empty() {
            return Ok(requests.iter().map(|_| Ok(Vec::new())).collect());
        }
        // One chain of rows per thread, joined once per batch (not per step);
        // whole tiles of the dense kernel (8 rows for AVX-512, 4 for AVX2) where possible.
        let chains = rayon::current_num_threads().max(1);
        let chunk = rows.len().div_ceil(chains).next_multiple_of(8);
        let results: Vec<Vec<Result<Pose, ModelError>>> = rows
            .par_chunks(chunk)
            .map(|chain| match self.config.kind {
                ModelKind::Diffusion => self.reverse(requests, chain),
                ModelKind::Regression => self.regress(requests, chain),
            })
            .collect::<Result<_, _>>()?;
        let mut out: Vec<Result<Vec<Pose>, ModelError>> = requests
            .iter()
            .map(|r| Ok(Vec::with_capacity(r.candidates)))
            .collect();
        for (&(i, _), res) in rows.iter().zip(results.into_iter().flatten()) {
            let res = res
                .map(|p| pose(p.rotation, self.config.denormalise(p.translation)))
                .and_then(|p| {
                    if p.translation.is_finite() && p.rotation.is_finite() {
                        Ok(p)
                    } else {
                        Err(ModelError::NonFiniteOutput { stage: "goal pose" })
                    }
                });
            // The first failing candidate (in candidate order) fails its request.
            match (&mut out[i], res) {
                (Ok(poses), Ok(p)) => poses.push(p),
                (slot @ Ok(_), Err(e)) => *slot = Err(e),
                (Err(_), _) => {}
            }
        }
        Ok(out)
    }

    /// The candidate's own RNG stream.
    fn rng(requests: &[Prepared], (i, c): (usize, usize)) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(requests[i].seed);
        rng.set_stream(requests[i].first_stream + c as u64);
        rng
    }

    fn outputs(v: &[f32]) -> Vec<Noise> {
        v.chunks_exact(6)
            .map(|c| [Vec3::new(c[0], c[1], c[2]), Vec3::new(c[3], c[4], c[5])])
            .collect()
    }

    /// The reverse diffusion of one chain of rows. A row whose step fails
    /// (non-finite network output) stays frozen at its last finite state and
    /// draws no more random numbers; its error fails its request.
    fn reverse(
        &self,
        requests: &[Prepared],
        chain: &[(usize, usize)],
    ) -> Result<Vec<Result<Pose, ModelError>>, ModelError> {
        let mut rngs: Vec<ChaCha8Rng> = chain.iter().map(|&row| Self::rng(requests, row)).collect();
        let mut x: Vec<Pose> = rngs
            .iter_mut()
            .map(|rng| self.scheduler.sample_prior(rng))
            .collect::<Result<_, _>>()?;
        let mut failed: Vec<Option<ModelError>> = chain.iter().map(|_| None).collect();
        let contexts: Vec<&TokenTable> = chain.iter().map(|&(i, _)| &requests[i].tokens).collect();
        let (mut features, mut out, mut scratch) =
            (Vec::new(), vec![0f32; chain.len() * 6], Scratch::default());
        for (step, time) in self.time_tables.iter().enumerate() {
            features.clear();
            features.extend(x.iter().flat_map(state_features));
            self.fast.step(&contexts, &features, time, &mut out, &mut scratch);
            for (k, o) in Self::outputs(&out).iter().enumerate() {
                if failed[k].is_some() {
                    continue;
                }
                match self.scheduler.step(o, step, &x[k], &mut rngs[k]) {
                    Ok(next) => x[k] = next,
                    Err(e) => failed[k] = Some(e.into()),
                }
            }
        }
        Ok(x.into_iter()
            .zip(failed)
            .map(|(p, f)| match f {
                None => Ok(p),
                Some(e) => Err(e),
            })
            .collect())
    }

    /// The regression baseline: one evaluation at pose 0, t = 0.
    fn regress(
        &self,
        requests: &[Prepared],
        chain: &[(usize, usize)],
    ) -> Result<Vec<Result<Pose, ModelError>>, ModelError> {
        let contexts: Vec<&TokenTable> = chain.iter().map(|&(i, _)| &requests[i].tokens).collect();
        let mut out = vec![0f32; chain.len() * 6];
        let zeros = vec![0f32; chain.len() * 9];
        self.fast.step(
            &contexts,
            &zeros,
            &self.time_zero,
            &mut out,
            &mut Scratch::default(),
        );
        Ok(Self::outputs(&out)
            .into_iter()
            .map(|o| Ok(pose(so3_exp(o[1]), o[0])))
            .collect())
    }
}
