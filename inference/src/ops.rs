//! Fused CPU kernels for the encoder's three hot spots, each with its backward pass.
//!
//! candle builds a ReLU layer from a broadcast add and a ReLU, a max-pool from a reduction
//! whose backward compares every input with the broadcast maximum, and the grouped first
//! layer from a gather, a broadcast subtract and a ReLU: each a full pass over (and a fresh
//! allocation of) tensors of up to B·512·32 rows. These do each in one pass, and the last
//! layer of a shared MLP and its max-pool together, so its activation is never stored. Off the CPU
//! (the `cuda` feature) the same functions fall back to candle's composite ops, so every
//! device computes the same function.

use std::sync::OnceLock;

use candle_core::{CpuStorage, CustomOp1, CustomOp2, CustomOp3, Layout, Shape, Tensor};

type CandleResult<T> = candle_core::Result<T>;

/// The contiguous f32 slice of a storage, or an error naming the op.
fn f32_slice<'a>(
    storage: &'a CpuStorage,
    layout: &Layout,
    op: &'static str,
) -> CandleResult<&'a [f32]> {
    let values = match storage {
        CpuStorage::F32(values) => values,
        _ => return Err(candle_core::Error::Msg(format!("{op}: f32 only"))),
    };
    match layout.contiguous_offsets() {
        Some((start, end)) => Ok(&values[start..end]),
        None => Err(candle_core::Error::Msg(format!(
            "{op}: needs a contiguous input"
        ))),
    }
}

/// `relu(x + bias)` for rows `x` [M, C] and `bias` [C].
pub fn bias_relu(x: &Tensor, bias: &Tensor) -> CandleResult<Tensor> {
    if !x.device().is_cpu() {
        return x.broadcast_add(bias)?.relu();
    }
    x.contiguous()?.apply_op2(&bias.contiguous()?, BiasRelu)
}

/// `silu(x + bias)` for rows `x` [M, C] and `bias` [C] (the denoiser's layers), with an exp
/// the compiler can vectorise (candle's calls libm once per value).
pub fn bias_silu(x: &Tensor, bias: &Tensor) -> CandleResult<Tensor> {
    if !x.device().is_cpu() {
        return x.broadcast_add(bias)?.silu();
    }
    x.contiguous()?.apply_op2(&bias.contiguous()?, BiasSilu)
}

/// `max_k relu(x[g·K + k] + bias)` → [G, C] for rows `x` [G·K, C], `bias` [C]: a shared
/// MLP's last layer and the max-pool over each group in one pass, so the [G·K, C] activation
/// is never stored; the gradient goes to each (group, channel)'s first maximum.
pub fn bias_relu_max(x: &Tensor, bias: &Tensor, groups: usize) -> CandleResult<Tensor> {
    let (rows, c) = x.dims2()?;
    if !x.device().is_cpu() {
        return x
            .broadcast_add(bias)?
            .relu()?
            .reshape((groups, rows / groups.max(1), c))?
            .max(1);
    }
    x.contiguous()?.apply_op2(
        &bias.contiguous()?,
        BiasReluMax {
            groups,
            argmax: OnceLock::new(),
        },
    )
}

/// `relu(points[groups[g·K + k]] − centres[g])` → [G·K, C], for per-point terms `points`
/// [P, C], per-centre terms `centres` [G, C] and `groups` [G·K] (u32 rows of `points`): the
/// first layer of a set abstraction applied before the gather, so its matmul runs once per
/// point instead of once per (centre, neighbour).
pub fn gather_sub_relu(points: &Tensor, centres: &Tensor, groups: &Tensor) -> CandleResult<Tensor> {
    let (g, c) = centres.dims2()?;
    let k = groups.dim(0)? / g.max(1);
    if !points.device().is_cpu() {
        return points
            .index_select(groups, 0)?
            .reshape((g, k, c))?
            .broadcast_sub(&centres.reshape((g, 1, c))?)?
            .relu()?
            .reshape((g * k, c));
    }
    points
        .contiguous()?
        .apply_op3(&centres.contiguous()?, &groups.contiguous()?, GatherSubRelu)
}

/// ReLU that keeps a NaN a NaN (`f32::max` would turn it into 0).
#[inline]
fn relu(v: f32) -> f32 {
    if v < 0.0 {
        0.0
    } else {
        v
    }
}

/// `grad` where `y > 0`, else 0 (ReLU's backward from its output).
fn relu_mask(y: &Tensor, grad: &Tensor) -> CandleResult<Tensor> {
    y.contiguous()?
        .apply_op2_no_bwd(&grad.contiguous()?, &ReluMask)
}

/// The sum over the middle axis of `x` [G, K, C] → [G, C] (no gradient): candle's sum over a
/// leading axis takes a divide per element.
fn group_sum(x: &Tensor) -> CandleResult<Tensor> {
    if !x.device().is_cpu() {
        return x.sum(1);
    }
    x.contiguous()?.apply_op1_no_bwd(&GroupSum)
}

struct GroupSum;

impl CustomOp1 for GroupSum {
    fn name(&self) -> &'static str {
        "group-sum"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> CandleResult<(CpuStorage, Shape)> {
        let x = f32_slice(storage, layout, self.name())?;
        let (g, k, c) = layout.shape().dims3()?;
        let mut out = vec![0.0f32; g * c];
        if k > 0 && c > 0 {
            for (group, sums) in x.chunks_exact(k * c).zip(out.chunks_exact_mut(c)) {
                for row in group.chunks_exact(c) {
                    for (s, &v) in sums.iter_mut().zip(row) {
                        *s += v;
                    }
                }
            }
        }
        Ok((CpuStorage::F32(out), Shape::from((g, c))))
    }
}

/// `f(x[m, c] + bias[c])` over rows `x` [M, C] (the bias-and-activation ops' one pass).
fn map_rows_with_bias(
    s1: &CpuStorage,
    l1: &Layout,
    s2: &CpuStorage,
    l2: &Layout,
    op: &'static str,
    f: impl Fn(f32) -> f32,
) -> CandleResult<(CpuStorage, Shape)> {
    let x = f32_slice(s1, l1, op)?;
    let bias = f32_slice(s2, l2, op)?;
    let (_, c) = l1.shape().dims2()?;
    if bias.len() != c || c == 0 {
        return Err(candle_core::Error::Msg(format!(
            "{op}: bias of {} for rows of {c}",
            bias.len()
        )));
    }
    let mut out = Vec::with_capacity(x.len());
    for row in x.chunks_exact(c) {
        out.extend(row.iter().zip(bias).map(|(v, b)| f(v + b)));
    }
    Ok((CpuStorage::F32(out), l1.shape().clone()))
}

/// The bias gradient of a bias-and-activation op: `grad_x` summed over its rows.
fn bias_gradient(grad_x: &Tensor) -> CandleResult<Tensor> {
    let (m, c) = grad_x.dims2()?;
    group_sum(&grad_x.reshape((1, m, c))?)?.reshape(c)
}

struct BiasRelu;

impl CustomOp2 for BiasRelu {
    fn name(&self) -> &'static str {
        "bias-relu"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> CandleResult<(CpuStorage, Shape)> {
        map_rows_with_bias(s1, l1, s2, l2, self.name(), relu)
    }

    fn bwd(
        &self,
        _x: &Tensor,
        _bias: &Tensor,
        y: &Tensor,
        grad: &Tensor,
    ) -> CandleResult<(Option<Tensor>, Option<Tensor>)> {
        let grad_x = relu_mask(y, grad)?;
        let grad_bias = bias_gradient(&grad_x)?;
        Ok((Some(grad_x), Some(grad_bias)))
    }
}

/// e^x to about 2e-7 relative, NaN for NaN: x = n·ln 2 + r with n an integer (ln 2 split in
/// two so r keeps its precision), e^r by Cephes' degree-7 polynomial, 2^n put in the exponent's
/// bits. x is clamped to [−87, 88], where f32's e^x stays normal and finite.
#[inline]
fn fast_exp(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // Round to nearest without a rounding instruction: 1.5·2²³ pushes the fraction out.
    const SHIFT: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * std::f32::consts::LOG2_E + SHIFT) - SHIFT;
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = ((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 1.666_666_5e-1)
        * r
        + 0.5;
    let e_r = p * r * r + r + 1.0;
    let scale = f32::from_bits(((n as i32 + 127) as u32) << 23);
    e_r * scale
}

/// x·σ(x).
#[inline]
fn silu(x: f32) -> f32 {
    x / (1.0 + fast_exp(-x))
}

/// d silu / dx = σ(x)·(1 + x·(1 − σ(x))).
#[inline]
fn silu_slope(x: f32) -> f32 {
    let sigma = 1.0 / (1.0 + fast_exp(-x));
    sigma * (1.0 + x * (1.0 - sigma))
}

struct BiasSilu;

impl CustomOp2 for BiasSilu {
    fn name(&self) -> &'static str {
        "bias-silu"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> CandleResult<(CpuStorage, Shape)> {
        map_rows_with_bias(s1, l1, s2, l2, self.name(), silu)
    }

    fn bwd(
        &self,
        x: &Tensor,
        bias: &Tensor,
        _y: &Tensor,
        grad: &Tensor,
    ) -> CandleResult<(Option<Tensor>, Option<Tensor>)> {
        let grad_x = x.contiguous()?.apply_op3_no_bwd(
            &bias.contiguous()?,
            &grad.contiguous()?,
            &BiasSiluGrad,
        )?;
        let grad_bias = bias_gradient(&grad_x)?;
        Ok((Some(grad_x), Some(grad_bias)))
    }
}

/// `grad · silu'(x + bias)`.
struct BiasSiluGrad;

impl CustomOp3 for BiasSiluGrad {
    fn name(&self) -> &'static str {
        "bias-silu-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> CandleResult<(CpuStorage, Shape)> {
        let x = f32_slice(s1, l1, self.name())?;
        let bias = f32_slice(s2, l2, self.name())?;
        let grad = f32_slice(s3, l3, self.name())?;
        let (_, c) = l1.shape().dims2()?;
        if bias.len() != c || grad.len() != x.len() || c == 0 {
            return Err(candle_core::Error::Msg(
                "bias-silu-grad: shapes differ".into(),
            ));
        }
        let mut out = Vec::with_capacity(x.len());
        for (row, grad) in x.chunks_exact(c).zip(grad.chunks_exact(c)) {
            out.extend(
                row.iter()
                    .zip(bias)
                    .zip(grad)
                    .map(|((v, b), g)| g * silu_slope(v + b)),
            );
        }
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }
}

struct ReluMask;

impl CustomOp2 for ReluMask {
    fn name(&self) -> &'static str {
        "relu-mask"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> CandleResult<(CpuStorage, Shape)> {
        let y = f32_slice(s1, l1, self.name())?;
        let grad = f32_slice(s2, l2, self.name())?;
        if y.len() != grad.len() {
            return Err(candle_core::Error::Msg("relu-mask: shapes differ".into()));
        }
        let out = y
            .iter()
            .zip(grad)
            .map(|(&y, &g)| if y > 0.0 { g } else { 0.0 })
            .collect();
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }
}

struct BiasReluMax {
    groups: usize,
    /// Row within its group of each (group, channel)'s maximum, from the forward pass.
    argmax: OnceLock<Vec<u32>>,
}

impl CustomOp2 for BiasReluMax {
    fn name(&self) -> &'static str {
        "bias-relu-max"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> CandleResult<(CpuStorage, Shape)> {
        let x = f32_slice(s1, l1, self.name())?;
        let bias = f32_slice(s2, l2, self.name())?;
        let (rows, c) = l1.shape().dims2()?;
        let g = self.groups;
        if g == 0 || rows % g != 0 || rows == 0 || bias.len() != c {
            return Err(candle_core::Error::Msg(format!(
                "bias-relu-max: {rows} rows of {c} in {g} groups, bias of {}",
                bias.len()
            )));
        }
        let k = rows / g;
        let mut out = Vec::with_capacity(g * c);
        let mut argmax = vec![0u32; g * c];
        for (group, values) in x.chunks_exact(k * c).enumerate() {
            let start = out.len();
            out.extend(values[..c].iter().zip(bias).map(|(v, b)| v + b));
            let best = &mut out[start..];
            let at = &mut argmax[group * c..(group + 1) * c];
            for (row, values) in values.chunks_exact(c).enumerate().skip(1) {
                for channel in 0..c {
                    let v = values[channel] + bias[channel];
                    // NaN wins and stays, as candle's max keeps it.
                    if v > best[channel] || (v.is_nan() && !best[channel].is_nan()) {
                        best[channel] = v;
                        at[channel] = row as u32;
                    }
                }
            }
            best.iter_mut().for_each(|v| *v = relu(*v));
        }
        // A second forward through the same op instance cannot happen (candle builds one
        // per call); keep the first's indices if it did.
        let _ = self.argmax.set(argmax);
        Ok((CpuStorage::F32(out), Shape::from((g, c))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        _bias: &Tensor,
        pooled: &Tensor,
        grad: &Tensor,
    ) -> CandleResult<(Option<Tensor>, Option<Tensor>)> {
        let argmax = self.argmax.get().ok_or_else(|| {
            candle_core::Error::Msg("bias-relu-max: backward before forward".into())
        })?;
        let (rows, c) = x.dims2()?;
        let k = rows / self.groups;
        let pooled = pooled.flatten_all()?.to_vec1::<f32>()?;
        let grad = grad.contiguous()?.flatten_all()?.to_vec1::<f32>()?;
        let mut grad_x = vec![0.0f32; rows * c];
        let mut grad_bias = vec![0.0f32; c];
        for (index, (&p, &g)) in pooled.iter().zip(&grad).enumerate() {
            if p > 0.0 {
                let (group, channel) = (index / c, index % c);
                let row = group * k + argmax[index] as usize;
                grad_x[row * c + channel] = g;
                grad_bias[channel] += g;
            }
        }
        let device = x.device();
        Ok((
            Some(Tensor::from_vec(grad_x, (rows, c), device)?),
            Some(Tensor::from_vec(grad_bias, c, device)?),
        ))
    }
}

struct GatherSubRelu;

impl GatherSubRelu {
    fn groups<'a>(storage: &'a CpuStorage, layout: &Layout) -> CandleResult<&'a [u32]> {
        let values = match storage {
            CpuStorage::U32(values) => values,
            _ => {
                return Err(candle_core::Error::Msg(
                    "gather-sub-relu: groups must be u32".into(),
                ))
            }
        };
        match layout.contiguous_offsets() {
            Some((start, end)) => Ok(&values[start..end]),
            None => Err(candle_core::Error::Msg(
                "gather-sub-relu: needs contiguous groups".into(),
            )),
        }
    }
}

impl CustomOp3 for GatherSubRelu {
    fn name(&self) -> &'static str {
        "gather-sub-relu"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> CandleResult<(CpuStorage, Shape)> {
        let points = f32_slice(s1, l1, self.name())?;
        let centres = f32_slice(s2, l2, self.name())?;
        let groups = Self::groups(s3, l3)?;
        let (p, c) = l1.shape().dims2()?;
        let (g, c2) = l2.shape().dims2()?;
        if c != c2 || g == 0 || groups.len() % g != 0 {
            return Err(candle_core::Error::Msg(format!(
                "gather-sub-relu: points [{p}, {c}], centres [{g}, {c2}], {} group rows",
                groups.len()
            )));
        }
        let k = groups.len() / g;
        let mut out = Vec::with_capacity(groups.len() * c);
        for (group, rows) in groups.chunks_exact(k).enumerate() {
            let centre = &centres[group * c..(group + 1) * c];
            for &row in rows {
                let row = row as usize;
                if row >= p {
                    return Err(candle_core::Error::Msg(format!(
                        "gather-sub-relu: row {row} of {p} points"
                    )));
                }
                let point = &points[row * c..(row + 1) * c];
                out.extend(point.iter().zip(centre).map(|(a, b)| relu(a - b)));
            }
        }
        Ok((CpuStorage::F32(out), Shape::from((groups.len(), c))))
    }

    fn bwd(
        &self,
        points: &Tensor,
        centres: &Tensor,
        groups: &Tensor,
        y: &Tensor,
        grad: &Tensor,
    ) -> CandleResult<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (g, c) = centres.dims2()?;
        let k = groups.dim(0)? / g.max(1);
        let masked = relu_mask(y, grad)?;
        let grad_points = points.zeros_like()?.index_add(groups, &masked, 0)?;
        let grad_centres = group_sum(&masked.reshape((g, k, c))?)?.neg()?;
        Ok((Some(grad_points), Some(grad_centres), None))
    }
}

#[cfg(test)]
mod tests;
