//! The ε-predicting denoiser: an MLP with SiLU over [x_t, condition, time embedding]. Its
//! first layer is split by input, so the condition's term — the same for every step and
//! every candidate of one cloud — is computed once per cloud, not once per step.

use candle_core::{Device, Tensor};
use rand_chacha::ChaCha8Rng;
use shm_schema::DOF;

use crate::config::DenoiserConfig;
use crate::error::InferenceError;
use crate::layers::{Linear, Params};
use crate::ops::bias_silu;

/// The sinusoidal embedding of step `t`, `width` values (sin of the first half, cos of the
/// second), frequencies 1 … 1/10000 as in the transformer and DDPM papers.
pub fn time_embedding(t: usize, width: usize) -> Vec<f32> {
    let half = width / 2;
    let mut out = vec![0.0f32; width];
    for i in 0..half {
        let frequency = (-(10_000f64.ln()) * i as f64 / half as f64).exp();
        let angle = t as f64 * frequency;
        out[i] = angle.sin() as f32;
        out[half + i] = angle.cos() as f32;
    }
    out
}

/// The denoiser's layers.
#[derive(Debug, Clone)]
pub struct Denoiser {
    first_x: Linear,
    first_condition: Linear,
    first_time: Linear,
    rest: Vec<Linear>,
    time_table: Tensor,
}

impl Denoiser {
    /// New layers for a condition of `condition_width` values and `steps` diffusion steps.
    pub fn new(
        config: &DenoiserConfig,
        condition_width: usize,
        steps: usize,
        params: &mut Params,
        rng: &mut ChaCha8Rng,
        device: &Device,
    ) -> Result<Self, InferenceError> {
        let hidden = config.hidden;
        // The three parts of the first layer together are one layer over the concatenation:
        // each part is initialised for the whole input's fan-in.
        let bound = (6.0 / (DOF + condition_width + config.time_embedding) as f64).sqrt();
        let first_x =
            params.linear_with_bound("denoiser.0.x", DOF, hidden, true, bound, rng, device)?;
        let first_condition = params.linear_with_bound(
            "denoiser.0.condition",
            condition_width,
            hidden,
            false,
            bound,
            rng,
            device,
        )?;
        let first_time = params.linear_with_bound(
            "denoiser.0.time",
            config.time_embedding,
            hidden,
            false,
            bound,
            rng,
            device,
        )?;
        let mut rest = Vec::with_capacity(config.layers - 1);
        for layer in 1..config.layers {
            let last = layer + 1 == config.layers;
            let outputs = if last { DOF } else { hidden };
            rest.push(params.linear(
                &format!("denoiser.{layer}"),
                hidden,
                outputs,
                true,
                last,
                rng,
                device,
            )?);
        }
        let mut table = Vec::with_capacity(steps * config.time_embedding);
        for t in 0..steps {
            table.extend(time_embedding(t, config.time_embedding));
        }
        let time_table = Tensor::from_vec(table, (steps, config.time_embedding), device)?;
        Ok(Denoiser {
            first_x,
            first_condition,
            first_time,
            rest,
            time_table,
        })
    }

    /// The condition's term of the first layer, [M, hidden] for conditions [M, width].
    pub fn condition_term(&self, condition: &Tensor) -> Result<Tensor, InferenceError> {
        self.first_condition.forward(condition)
    }

    /// The time term of the first layer for steps `t` [M] (u32).
    pub fn time_term(&self, t: &Tensor) -> Result<Tensor, InferenceError> {
        self.first_time
            .forward(&self.time_table.index_select(t, 0)?)
    }

    /// The first layer's terms that do not depend on x_t: condition + time + bias,
    /// broadcast to [M, hidden] (a sampler computes them for all its steps at once).
    pub fn fixed_terms(
        &self,
        condition_term: &Tensor,
        time_term: &Tensor,
    ) -> Result<Tensor, InferenceError> {
        let terms = condition_term.broadcast_add(time_term)?;
        Ok(match &self.first_x.bias {
            Some(bias) => terms.broadcast_add(bias)?,
            None => terms,
        })
    }

    /// ε̂ [M, 26] for x_t [M, 26], with condition and time terms broadcastable to [M, hidden].
    pub fn forward(
        &self,
        x: &Tensor,
        condition_term: &Tensor,
        time_term: &Tensor,
    ) -> Result<Tensor, InferenceError> {
        self.forward_from_terms(x, &self.fixed_terms(condition_term, time_term)?)
    }

    /// ε̂ [M, 26] for x_t [M, 26] and the first layer's fixed terms, broadcastable to
    /// [M, hidden].
    pub fn forward_from_terms(&self, x: &Tensor, terms: &Tensor) -> Result<Tensor, InferenceError> {
        let pre = x.matmul(&self.first_x.weight)?;
        // The fixed terms are one row for every candidate (sampling) or one per row (training).
        let mut h = if terms.dim(0)? == 1 {
            bias_silu(&pre, &terms.squeeze(0)?)?
        } else {
            pre.broadcast_add(terms)?.silu()?
        };
        let last = self.rest.len() - 1;
        for (index, layer) in self.rest.iter().enumerate() {
            if index == last {
                h = layer.forward(&h)?;
            } else {
                let y = h.matmul(&layer.weight)?;
                h = match &layer.bias {
                    Some(bias) => bias_silu(&y, bias)?,
                    None => y.silu()?,
                };
            }
        }
        Ok(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_time_embedding_is_bounded_and_tells_steps_apart() {
        let a = time_embedding(3, 128);
        let b = time_embedding(4, 128);
        assert!(a.iter().all(|v| v.abs() <= 1.0));
        assert_eq!(time_embedding(0, 8)[..4], [0.0; 4]);
        assert_eq!(time_embedding(0, 8)[4..], [1.0; 4]);
        let distance: f32 = a.iter().zip(&b).map(|(x, y)| (x - y).powi(2)).sum();
        assert!(distance > 0.1);
    }
}
