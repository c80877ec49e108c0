//! The learned parameters, by name, and the one layer the network is made of.
//!
//! Weights are initialised from a seeded ChaCha generator (candle's own initialisers draw
//! from an unseeded one), so a model is a function of its seed. Weights are stored [in, out],
//! so a forward pass is one matmul without a transpose.

use candle_core::{Device, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::error::InferenceError;

/// Every learned tensor, by name, in creation order (the checkpoint's order).
#[derive(Debug, Default)]
pub struct Params {
    vars: Vec<(String, Var)>,
}

impl Params {
    /// A new tensor `name` of `shape`, uniform in ±`bound`.
    fn uniform(
        &mut self,
        name: String,
        shape: &[usize],
        bound: f64,
        rng: &mut ChaCha8Rng,
        device: &Device,
    ) -> Result<Tensor, InferenceError> {
        let count: usize = shape.iter().product();
        let values: Vec<f32> = (0..count)
            .map(|_| rng.random_range(-bound..=bound) as f32)
            .collect();
        let var = Var::from_vec(values, shape, device)?;
        let tensor = var.as_tensor().clone();
        self.vars.push((name, var));
        Ok(tensor)
    }

    /// A linear layer `in → out`; `output` marks a network's last layer (smaller weights, as a
    /// prediction starts near zero), the others are scaled for a ReLU/SiLU after them.
    #[allow(clippy::too_many_arguments)]
    pub fn linear(
        &mut self,
        name: &str,
        inputs: usize,
        outputs: usize,
        with_bias: bool,
        output: bool,
        rng: &mut ChaCha8Rng,
        device: &Device,
    ) -> Result<Linear, InferenceError> {
        let bound = if output {
            (1.0 / inputs as f64).sqrt()
        } else {
            (6.0 / inputs as f64).sqrt()
        };
        self.linear_with_bound(name, inputs, outputs, with_bias, bound, rng, device)
    }

    /// A linear layer with weights uniform in ±`bound` (a layer that is one part of a wider
    /// input is initialised for the whole input's fan-in).
    #[allow(clippy::too_many_arguments)]
    pub fn linear_with_bound(
        &mut self,
        name: &str,
        inputs: usize,
        outputs: usize,
        with_bias: bool,
        bound: f64,
        rng: &mut ChaCha8Rng,
        device: &Device,
    ) -> Result<Linear, InferenceError> {
        let weight = self.uniform(
            format!("{name}.weight"),
            &[inputs, outputs],
            bound,
            rng,
            device,
        )?;
        let bias = if with_bias {
            Some(self.uniform(format!("{name}.bias"), &[outputs], 0.0, rng, device)?)
        } else {
            None
        };
        Ok(Linear { weight, bias })
    }

    /// The tensors, by name.
    pub fn vars(&self) -> &[(String, Var)] {
        &self.vars
    }

    /// Number of learned values.
    pub fn count(&self) -> usize {
        self.vars.iter().map(|(_, v)| v.elem_count()).sum()
    }

    /// Replace every tensor's value with `values`' tensor of the same name and shape.
    pub fn assign(
        &self,
        mut values: impl FnMut(&str) -> Option<Tensor>,
    ) -> Result<(), InferenceError> {
        for (name, var) in &self.vars {
            let value = values(name)
                .ok_or_else(|| InferenceError::Config(format!("no tensor named {name}")))?;
            if value.dims() != var.dims() {
                return Err(InferenceError::Config(format!(
                    "tensor {name} has shape {:?}, the network needs {:?}",
                    value.dims(),
                    var.dims()
                )));
            }
            var.set(&value.to_dtype(var.dtype())?)?;
        }
        Ok(())
    }
}

/// y = x W + b.
#[derive(Debug, Clone)]
pub struct Linear {
    /// [in, out].
    pub weight: Tensor,
    /// [out].
    pub bias: Option<Tensor>,
}

impl Linear {
    /// Apply to rows `x` [M, in].
    pub fn forward(&self, x: &Tensor) -> Result<Tensor, InferenceError> {
        let y = x.matmul(&self.weight)?;
        Ok(match &self.bias {
            Some(bias) => y.broadcast_add(bias)?,
            None => y,
        })
    }
}

/// Layers with a ReLU after each.
#[derive(Debug, Clone)]
pub struct ReluMlp {
    layers: Vec<Linear>,
}

impl ReluMlp {
    /// `inputs → widths…`.
    pub fn new(
        params: &mut Params,
        name: &str,
        inputs: usize,
        widths: &[usize],
        rng: &mut ChaCha8Rng,
        device: &Device,
    ) -> Result<Self, InferenceError> {
        let mut layers = Vec::with_capacity(widths.len());
        let mut width_in = inputs;
        for (index, &width) in widths.iter().enumerate() {
            layers.push(params.linear(
                &format!("{name}.{index}"),
                width_in,
                width,
                true,
                false,
                rng,
                device,
            )?);
            width_in = width;
        }
        Ok(ReluMlp { layers })
    }

    /// Apply to rows.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor, InferenceError> {
        self.forward_layers(x, &self.layers)
    }

    /// The first layer (a set abstraction applies it before its gather).
    pub fn first(&self) -> Option<&Linear> {
        self.layers.first()
    }

    /// Max-pooled over each of `groups` equal groups of rows: `x` through every layer.
    pub fn forward_pooled(&self, x: &Tensor, groups: usize) -> Result<Tensor, InferenceError> {
        self.pooled(x, &self.layers, groups)
    }

    /// Max-pooled over groups: rows `h`, the first layer's output, through the other layers.
    pub fn forward_after_first_pooled(
        &self,
        h: &Tensor,
        groups: usize,
    ) -> Result<Tensor, InferenceError> {
        self.pooled(h, self.layers.get(1..).unwrap_or(&[]), groups)
    }

    /// The last layer and the pool fused (its activation is never stored); with no layer
    /// left, the pool of `x` itself (already ≥ 0, so a zero bias and ReLU change nothing).
    fn pooled(
        &self,
        x: &Tensor,
        layers: &[Linear],
        groups: usize,
    ) -> Result<Tensor, InferenceError> {
        let Some((last, before)) = layers.split_last() else {
            let zeros = Tensor::zeros(x.dim(1)?, x.dtype(), x.device())?;
            return Ok(crate::ops::bias_relu_max(x, &zeros, groups)?);
        };
        let h = self.forward_layers(x, before)?;
        let y = h.matmul(&last.weight)?;
        let bias = match &last.bias {
            Some(bias) => bias.clone(),
            None => Tensor::zeros(y.dim(1)?, y.dtype(), y.device())?,
        };
        Ok(crate::ops::bias_relu_max(&y, &bias, groups)?)
    }

    fn forward_layers(&self, x: &Tensor, layers: &[Linear]) -> Result<Tensor, InferenceError> {
        let mut h = x.clone();
        for layer in layers {
            let y = h.matmul(&layer.weight)?;
            h = match &layer.bias {
                Some(bias) => crate::ops::bias_relu(&y, bias)?,
                None => y.relu()?,
            };
        }
        Ok(h)
    }
}
