//! The depth noise's random numbers: a counter-based stream per frame (the same seed and frame
//! index give the same draws, whatever else was rendered before) and a quantile table that turns
//! 16 random bits into a standard normal draw.

/// SplitMix64's output function: a strong 64-bit mix.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Entries of the standard normal quantile table: 16 random bits pick one.
const NORMAL_TABLE_LEN: usize = 1 << 16;

/// `Φ⁻¹((k + ½) / 65536)` for every k: a standard normal draw is then one table look-up (the
/// tails end at ±4.2 σ), four per 64-bit random number, instead of a Box–Muller transform's
/// log and sine (which took a third of the frame).
fn normal_table() -> &'static [f32] {
    static TABLE: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        (0..NORMAL_TABLE_LEN)
            .map(|k| inverse_normal_cdf((k as f64 + 0.5) / NORMAL_TABLE_LEN as f64) as f32)
            .collect()
    })
}

/// The standard normal quantile function for p in (0, 1), by Acklam's rational approximation
/// (relative error below 1.2e-9).
fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const P_LOW: f64 = 0.024_25;
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - P_LOW {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// Standard normal draws for one frame: a SplitMix64 stream seeded from (seed, frame), each
/// 64-bit output giving four draws from [`normal_table`].
#[derive(Clone, Debug)]
pub(super) struct NoiseStream {
    state: u64,
    table: &'static [f32],
    bits: u64,
    left: u32,
}

impl NoiseStream {
    pub(super) fn new(seed: u64, frame: u64) -> Self {
        NoiseStream {
            state: mix64(seed ^ mix64(frame.wrapping_add(0x9e37_79b9_7f4a_7c15))),
            table: normal_table(),
            bits: 0,
            left: 0,
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix64(self.state)
    }

    pub(super) fn next_gaussian(&mut self) -> f32 {
        if self.left == 0 {
            self.bits = self.next_u64();
            self.left = 4;
        }
        let index = (self.bits & 0xffff) as usize;
        self.bits >>= 16;
        self.left -= 1;
        self.table[index]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_noise_is_standard_normal_and_repeatable() {
        let mut a = NoiseStream::new(7, 3);
        let draws: Vec<f32> = (0..200_000).map(|_| a.next_gaussian()).collect();
        let n = draws.len() as f64;
        let mean = draws.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
        let var = draws
            .iter()
            .map(|&x| (f64::from(x) - mean).powi(2))
            .sum::<f64>()
            / n;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
        let mut b = NoiseStream::new(7, 3);
        assert!(draws.iter().take(100).all(|&x| x == b.next_gaussian()));
        let mut c = NoiseStream::new(7, 4);
        assert_ne!(draws[0], c.next_gaussian());
    }

    #[test]
    fn the_quantile_function_matches_known_values() {
        for (p, z) in [
            (0.5, 0.0),
            (0.975, 1.959_963_984_540_054),
            (0.001, -3.090_232_306_167_813),
            (0.8413447460685429, 1.0),
        ] {
            assert!((inverse_normal_cdf(p) - z).abs() < 1e-8, "Φ⁻¹({p})");
        }
    }
}
