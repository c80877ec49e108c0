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
        let mut h = x.clone();
        for layer in &self.layers {
            h = layer.forward(&h)?.relu()?;
        }
        Ok(h)
    }
}
