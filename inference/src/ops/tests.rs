//! The fused kernels against candle's own composite ops: values, every gradient, NaN.

use super::*;
use candle_core::{Device, Var};

fn random(shape: &[usize], seed: u64) -> Var {
    let n: usize = shape.iter().product();
    let values: Vec<f32> = (0..n)
        .map(|i| {
            let x = (i as u64 * 2654435761 + seed * 97) % 1000;
            x as f32 / 500.0 - 1.0
        })
        .collect();
    Var::from_vec(values, shape, &Device::Cpu).expect("var")
}

fn close(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .expect("sub")
        .abs()
        .expect("abs")
        .flatten_all()
        .expect("flat")
        .max(0)
        .expect("max")
        .to_scalar::<f32>()
        .expect("scalar")
}

/// Each output weighted differently, so every entry of every gradient is checked.
fn check_gradients(fused: &Tensor, plain: &Tensor, weights: &Var, vars: &[&Var]) {
    assert!(close(fused, plain) < 1e-6, "{fused} {plain}");
    let loss = |t: &Tensor| (t * weights.as_tensor()).and_then(|t| t.sum_all());
    let g_fused = loss(fused).and_then(|l| l.backward()).expect("backward");
    let g_plain = loss(plain).and_then(|l| l.backward()).expect("backward");
    for var in vars {
        let a = g_fused.get(var.as_tensor()).expect("grad");
        let b = g_plain.get(var.as_tensor()).expect("grad");
        assert!(close(a, b) < 1e-5, "{a} {b}");
    }
}

#[test]
fn bias_relu_computes_and_differentiates_as_candles_composite() {
    let x = random(&[24, 5], 1);
    let bias = random(&[5], 2);
    let weights = random(&[24, 5], 3);
    let fused = bias_relu(x.as_tensor(), bias.as_tensor()).expect("fused");
    let plain = x
        .as_tensor()
        .broadcast_add(bias.as_tensor())
        .and_then(|t| t.relu())
        .expect("plain");
    check_gradients(&fused, &plain, &weights, &[&x, &bias]);
}

#[test]
fn bias_silu_computes_and_differentiates_as_candles_composite() {
    let x = random(&[24, 5], 7);
    let bias = random(&[5], 8);
    let weights = random(&[24, 5], 9);
    // Spread the inputs over ±8 so both tails of the exp are exercised.
    let wide = (x.as_tensor() * 8.0).expect("scale");
    let fused = bias_silu(&wide, bias.as_tensor()).expect("fused");
    let plain = wide
        .broadcast_add(bias.as_tensor())
        .and_then(|t| t.silu())
        .expect("plain");
    check_gradients(&fused, &plain, &weights, &[&x, &bias]);
}

#[test]
fn the_fast_exp_is_close_to_libms_over_its_range_and_keeps_nan() {
    let mut worst = 0.0f32;
    for i in -8700..=8800 {
        let x = i as f32 * 0.01;
        let relative = (fast_exp(x) - x.exp()).abs() / x.exp();
        worst = worst.max(relative);
    }
    assert!(worst < 1e-6, "worst relative error {worst}");
    assert!(fast_exp(f32::NAN).is_nan());
    assert!(silu(f32::NAN).is_nan());
    assert!(silu(-200.0).abs() < 1e-30);
    assert_eq!(silu(200.0), 200.0);
}

#[test]
fn bias_relu_max_computes_and_differentiates_as_candles_composite() {
    let x = random(&[24, 5], 4);
    let bias = random(&[5], 5);
    let weights = random(&[6, 5], 6);
    let fused = bias_relu_max(x.as_tensor(), bias.as_tensor(), 6).expect("fused");
    let plain = x
        .as_tensor()
        .broadcast_add(bias.as_tensor())
        .and_then(|t| t.relu())
        .and_then(|t| t.reshape((6, 4, 5)))
        .and_then(|t| t.max(1))
        .expect("plain");
    // Some pooled channels are 0 (every row negative): no gradient flows there.
    let zeros = fused
        .flatten_all()
        .and_then(|t| t.to_vec1::<f32>())
        .expect("values")
        .iter()
        .filter(|&&v| v == 0.0)
        .count();
    assert!(zeros > 0 && zeros < 30, "{zeros} of 30 pooled values are 0");
    check_gradients(&fused, &plain, &weights, &[&x, &bias]);
    // Rows that do not split into the groups are an error.
    assert!(bias_relu_max(x.as_tensor(), bias.as_tensor(), 5).is_err());
}

#[test]
fn gather_sub_relu_matches_gather_then_subtract() {
    let points = random(&[7, 3], 4);
    let centres = random(&[2, 3], 5);
    let groups =
        Tensor::from_vec(vec![0u32, 3, 3, 6, 1, 2, 5, 0], 8, &Device::Cpu).expect("groups");
    let weights = random(&[8, 3], 6);
    let fused = gather_sub_relu(points.as_tensor(), centres.as_tensor(), &groups).expect("fused");
    let plain = points
        .as_tensor()
        .index_select(&groups, 0)
        .and_then(|t| t.reshape((2, 4, 3)))
        .and_then(|t| t.broadcast_sub(&centres.as_tensor().reshape((2, 1, 3))?))
        .and_then(|t| t.relu())
        .and_then(|t| t.reshape((8, 3)))
        .expect("plain");
    assert!(close(&fused, &plain) < 1e-6);
    let loss = |t: &Tensor| (t * weights.as_tensor()).and_then(|t| t.sum_all());
    let g_fused = loss(&fused).and_then(|l| l.backward()).expect("backward");
    let g_plain = loss(&plain).and_then(|l| l.backward()).expect("backward");
    for var in [&points, &centres] {
        let a = g_fused.get(var.as_tensor()).expect("grad");
        let b = g_plain.get(var.as_tensor()).expect("grad");
        assert!(close(a, b) < 1e-5, "{a} {b}");
    }
    // A row past the points is an error, not a read out of bounds.
    let bad = Tensor::from_vec(vec![0u32, 9], 2, &Device::Cpu).expect("bad");
    assert!(gather_sub_relu(
        points.as_tensor(),
        &centres.as_tensor().narrow(0, 0, 1).expect("n"),
        &bad
    )
    .is_err());
}

#[test]
fn a_nan_input_stays_nan_through_the_fused_ops() {
    let x = Tensor::from_vec(vec![1.0f32, f32::NAN, 2.0, 0.5], (2, 2), &Device::Cpu).expect("x");
    let zero = Tensor::zeros(2, candle_core::DType::F32, &Device::Cpu).expect("zero");
    let y = bias_relu_max(&x, &zero, 1)
        .and_then(|t| t.to_vec2::<f32>())
        .expect("max");
    assert_eq!(y[0][0], 2.0);
    assert!(y[0][1].is_nan());
    let y = bias_relu(&x, &zero)
        .and_then(|t| t.to_vec2::<f32>())
        .expect("relu");
    assert!(y[0][1].is_nan());
}
