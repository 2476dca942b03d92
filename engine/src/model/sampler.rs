//! Batched reverse diffusion that exploits the network's structure (DESIGN §5):
//! rack tokens are computed once per rack at load, mug and instruction tokens
//! once per request, and each step runs the pose/time encoders, attention and
//! head once over *all* candidates of *all* requests.

use std::collections::HashMap;

use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::geometry::{Pose, Vec3, pose, so3_exp};
use crate::model::{Denoiser, ModelError, ModelKind, TrainedConfig, cloud_tensor, resample, state_features};
use crate::scene::Rack;
use crate::schedule::{HybridScheduler, Noise};

/// One request, ready to sample: its three context tokens and candidate count.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// `[3, d]`: mug, rack, language tokens.
    pub context: Tensor<2>,
    pub candidates: usize,
    /// Seed of this request's sampling stream.
    pub seed: u64,
}

/// A loaded model with its scheduler and cached rack tokens.
pub struct Sampler {
    pub config: TrainedConfig,
    pub model: Denoiser,
    pub scheduler: HybridScheduler,
    device: Device,
    rack_tokens: HashMap<String, Tensor<2>>,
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
        let mut s = Sampler {
            config,
            model,
            scheduler,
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

    /// Encode and cache one rack.
    pub fn add_rack(&mut self, rack: &Rack) {
        let cloud = Self::rack_cloud(&self.config, rack);
        let token = self.model.rack_token(cloud_tensor(&[cloud], &self.device));
        self.rack_tokens.insert(rack.meta.id.clone(), token);
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Encode a request: the mug cloud in the mug frame (resampled to the
    /// model's size), the rack id, the instruction embedding.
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
        let context = Tensor::cat(vec![m, rack_token.clone(), l], 0);
        // Checked here so that a request whose cloud overflows the encoder
        // never enters the shared diffusion batch.
        let values: Vec<f32> =
            context
                .clone()
                .into_data()
                .try_to_vec::<f32>()
                .map_err(|_| ModelError::NonFiniteOutput {
                    stage: "context tokens",
                })?;
        if values.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::NonFiniteOutput {
                stage: "context tokens",
            });
        }
        Ok(Prepared {
            context,
            candidates,
            seed,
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
        let total: usize = requests.iter().map(|r| r.candidates).sum();
        if total == 0 {
            return Ok(requests.iter().map(|_| Ok(Vec::new())).collect());
        }
        let d = self.config.net.d_model;
        // [B, 3, d]: each candidate carries its request's tokens.
        let context = Tensor::cat(
            requests
                .iter()
                .filter(|r| r.candidates > 0)
                .map(|r| {
                    r.context
                        .clone()
                        .unsqueeze_dim::<3>(0)
                        .expand([r.candidates as i64, 3, d as i64])
                })
                .collect(),
            0,
        );
        // One RNG stream per request, so a request's poses do not depend on its batch mates.
        let mut rngs: Vec<ChaCha8Rng> = requests
            .iter()
            .map(|r| ChaCha8Rng::seed_from_u64(r.seed))
            .collect();
        let owner: Vec<usize> = requests
            .iter()
            .enumerate()
            .flat_map(|(i, r)| std::iter::repeat_n(i, r.candidates))
            .collect();
        let mut failed: Vec<Option<ModelError>> = requests.iter().map(|_| None).collect();
        let poses = match self.config.kind {
            ModelKind::Diffusion => self.reverse(context, &owner, &mut rngs, &mut failed)?,
            ModelKind::Regression => self.regress(context, total),
        };
        let mut out: Vec<Vec<Pose>> = requests
            .iter()
            .map(|r| Vec::with_capacity(r.candidates))
            .collect();
        for (p, &i) in poses.into_iter().zip(&owner) {
            let p = pose(p.rotation, self.config.denormalise(p.translation));
            if failed[i].is_none() && !(p.translation.is_finite() && p.rotation.is_finite()) {
                failed[i] = Some(ModelError::NonFiniteOutput { stage: "goal pose" });
            }
            out[i].push(p);
        }
        Ok(out
            .into_iter()
            .zip(failed)
            .map(|(poses, f)| match f {
                None => Ok(poses),
                Some(e) => Err(e),
            })
            .collect())
    }

    fn features(&self, poses: &[Pose]) -> Tensor<2> {
        let flat: Vec<f32> = poses.iter().flat_map(state_features).collect();
        Tensor::<1>::from_floats(flat.as_slice(), &self.device).reshape([poses.len(), 9])
    }

    fn outputs(t: Tensor<2>) -> Vec<Noise> {
        let v: Vec<f32> = t.into_data().try_to_vec::<f32>().expect("f32 output");
        v.chunks_exact(6)
            .map(|c| [Vec3::new(c[0], c[1], c[2]), Vec3::new(c[3], c[4], c[5])])
            .collect()
    }

    /// The reverse diffusion. A row whose step fails (non-finite network
    /// output) marks its request in `failed`; that request's rows then stay
    /// frozen at their last finite state and draw no more random numbers.
    fn reverse(
        &self,
        context: Tensor<3>,
        owner: &[usize],
        rngs: &mut [ChaCha8Rng],
        failed: &mut [Option<ModelError>],
    ) -> Result<Vec<Pose>, ModelError> {
        let mut x: Vec<Pose> = owner
            .iter()
            .map(|&i| self.scheduler.sample_prior(&mut rngs[i]))
            .collect::<Result<_, _>>()?;
        let t_max = self.scheduler.schedule().len() as f32;
        for (step, &t) in self.scheduler.timesteps().iter().enumerate() {
            let tt = Tensor::<1>::full([x.len()], t as f32 / t_max, &self.device);
            let out = Self::outputs(self.model.step(context.clone(), self.features(&x), tt));
            for (k, (o, xi)) in out.iter().zip(x.iter_mut()).enumerate() {
                let i = owner[k];
                if failed[i].is_some() {
                    continue;
                }
                match self.scheduler.step(o, step, xi, &mut rngs[i]) {
                    Ok(next) => *xi = next,
                    Err(e) => failed[i] = Some(e.into()),
                }
            }
        }
        Ok(x)
    }

    fn regress(&self, context: Tensor<3>, n: usize) -> Vec<Pose> {
        let zeros = Tensor::<2>::zeros([n, 9], &self.device);
        let tt = Tensor::<1>::zeros([n], &self.device);
        Self::outputs(self.model.step(context, zeros, tt))
            .into_iter()
            .map(|o| pose(so3_exp(o[1]), o[0]))
            .collect()
    }
}

/// A seed stream for request `i` of a batch, from a base seed.
pub fn request_seed(base: u64, i: usize) -> u64 {
    let mut r = ChaCha8Rng::seed_from_u64(base);
    r.set_stream(i as u64);
    r.next_u64()
}
