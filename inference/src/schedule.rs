//! The DDPM noise schedule (Ho et al. 2020): linear β from `beta_start` to `beta_end` over T
//! steps, with the derived quantities the ε-prediction sampler needs at each step.

/// A schedule parameter that makes no sense.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScheduleError {
    /// The step count was zero.
    #[error("a DDPM needs at least one step, got {0}")]
    NoSteps(usize),
    /// β bounds were not 0 < start ≤ end < 1.
    #[error("beta range [{start}, {end}] must satisfy 0 < start <= end < 1")]
    BadBetas {
        /// First β.
        start: f64,
        /// Last β.
        end: f64,
    },
}

/// Per-step coefficients of a DDPM.
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseSchedule {
    betas: Vec<f64>,
    alphas_cumprod: Vec<f64>,
}

impl NoiseSchedule {
    /// The paper's schedule: T = 200, β linear from 1e-4 to 0.02.
    pub fn paper() -> Self {
        Self::linear(200, 1e-4, 0.02).unwrap_or_else(|_| unreachable!("constants are valid"))
    }

    /// Linear β from `beta_start` to `beta_end` over `steps` steps.
    pub fn linear(steps: usize, beta_start: f64, beta_end: f64) -> Result<Self, ScheduleError> {
        if steps == 0 {
            return Err(ScheduleError::NoSteps(steps));
        }
        let valid = beta_start.is_finite()
            && beta_end.is_finite()
            && beta_start > 0.0
            && beta_start <= beta_end
            && beta_end < 1.0;
        if !valid {
            return Err(ScheduleError::BadBetas {
                start: beta_start,
                end: beta_end,
            });
        }
        let betas: Vec<f64> = (0..steps)
            .map(|t| {
                let fraction = if steps == 1 {
                    0.0
                } else {
                    t as f64 / (steps - 1) as f64
                };
                beta_start + fraction * (beta_end - beta_start)
            })
            .collect();
        let mut product = 1.0;
        let alphas_cumprod = betas
            .iter()
            .map(|beta| {
                product *= 1.0 - beta;
                product
            })
            .collect();
        Ok(NoiseSchedule {
            betas,
            alphas_cumprod,
        })
    }

    /// Number of steps T.
    pub fn steps(&self) -> usize {
        self.betas.len()
    }

    /// β_t.
    pub fn beta(&self, t: usize) -> f64 {
        self.betas[t]
    }

    /// ᾱ_t = ∏_{s ≤ t} (1 − β_s).
    pub fn alpha_cumprod(&self, t: usize) -> f64 {
        self.alphas_cumprod[t]
    }

    /// Forward process: x_t = √ᾱ_t x_0 + √(1 − ᾱ_t) ε.
    pub fn noised(&self, t: usize, clean: f64, noise: f64) -> f64 {
        let alpha_bar = self.alphas_cumprod[t];
        alpha_bar.sqrt() * clean + (1.0 - alpha_bar).sqrt() * noise
    }

    /// Mean of p(x_{t−1} | x_t) given the predicted noise ε̂:
    /// (x_t − β_t / √(1 − ᾱ_t) · ε̂) / √(1 − β_t).
    pub fn posterior_mean(&self, t: usize, noisy: f64, predicted_noise: f64) -> f64 {
        let beta = self.betas[t];
        let alpha_bar = self.alphas_cumprod[t];
        (noisy - beta / (1.0 - alpha_bar).sqrt() * predicted_noise) / (1.0 - beta).sqrt()
    }

    /// Variance of p(x_{t−1} | x_t): the true posterior's β̃_t = β_t (1 − ᾱ_{t−1}) / (1 − ᾱ_t),
    /// 0 at t = 0.
    pub fn posterior_variance(&self, t: usize) -> f64 {
        if t == 0 {
            return 0.0;
        }
        let beta = self.betas[t];
        beta * (1.0 - self.alphas_cumprod[t - 1]) / (1.0 - self.alphas_cumprod[t])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_schedule_ends_nearly_pure_noise() {
        let schedule = NoiseSchedule::paper();
        assert_eq!(schedule.steps(), 200);
        assert!((schedule.beta(0) - 1e-4).abs() < 1e-15);
        assert!((schedule.beta(199) - 0.02).abs() < 1e-15);
        let last = schedule.alpha_cumprod(199);
        assert!(last > 0.0 && last < 0.15, "ᾱ_T = {last}");
        for t in 1..200 {
            assert!(schedule.alpha_cumprod(t) < schedule.alpha_cumprod(t - 1));
        }
    }

    #[test]
    fn the_posterior_mean_inverts_a_perfectly_predicted_step() {
        // With the exact noise, x_{t-1} from the mean equals √ᾱ_{t-1} x0 + ... only in
        // expectation; at t = 0 it must recover x0 exactly.
        let schedule = NoiseSchedule::paper();
        let clean = 0.7;
        let noise = -1.3;
        let noisy = schedule.noised(0, clean, noise);
        let recovered = schedule.posterior_mean(0, noisy, noise);
        assert!((recovered - clean).abs() < 1e-12);
        assert_eq!(schedule.posterior_variance(0), 0.0);
        assert!(schedule.posterior_variance(100) < schedule.beta(100));
    }

    #[test]
    fn bad_schedules_are_errors() {
        assert_eq!(
            NoiseSchedule::linear(0, 1e-4, 0.02),
            Err(ScheduleError::NoSteps(0))
        );
        assert!(NoiseSchedule::linear(10, 0.0, 0.02).is_err());
        assert!(NoiseSchedule::linear(10, 0.03, 0.02).is_err());
        assert!(NoiseSchedule::linear(10, 1e-4, f64::NAN).is_err());
    }
}
