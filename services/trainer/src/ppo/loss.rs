//! The PPO loss of one minibatch and its gradient with respect to the
//! network outputs (logits and values), computed by hand so the fused engine
//! can back-propagate it. Stable-Baselines3's definitions:
//!
//! ```text
//! ratio   = exp(log π(a|s) − log π_old(a|s))
//! L_pg    = −mean(min(ratio·A, clip(ratio, 1−ε, 1+ε)·A))
//! L_ent   = −mean(H(π(·|s)))
//! L_v     = mean((R − V(s))²)
//! L       = L_pg + c_ent·L_ent + c_v·L_v
//! ```

/// Inputs of one minibatch.
#[derive(Debug, Clone, Copy)]
pub struct Minibatch<'a> {
    /// Action logits, `[batch × n_actions]`.
    pub logits: &'a [f32],
    /// Predicted values, `[batch]`.
    pub values: &'a [f32],
    /// Actions taken, `[batch]`.
    pub actions: &'a [u8],
    /// Log-probabilities of those actions when they were taken, `[batch]`.
    pub old_log_probs: &'a [f32],
    /// Advantages (already normalised if configured), `[batch]`.
    pub advantages: &'a [f32],
    /// Value targets, `[batch]`.
    pub returns: &'a [f32],
}

/// Loss coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossConfig {
    /// Clip range ε of the ratio.
    pub clip_range: f32,
    /// Entropy coefficient.
    pub ent_coef: f32,
    /// Value-loss coefficient.
    pub vf_coef: f32,
}

/// The loss terms of a minibatch, or their means over an update.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct LossStats {
    /// `L_pg`.
    pub policy_loss: f32,
    /// `L_v` (before its coefficient).
    pub value_loss: f32,
    /// Mean entropy (the bonus's magnitude).
    pub entropy: f32,
    /// The total loss `L`.
    pub loss: f32,
    /// Fraction of samples whose ratio was clipped.
    pub clip_fraction: f32,
    /// `mean((ratio − 1) − log ratio)`, SB3's approximate KL.
    pub approx_kl: f32,
    /// Guidance: mean `−log π(advised)` over the advised samples (0
    /// without guidance).
    pub guide: f32,
}

impl LossStats {
    /// Adds `other`'s terms to these.
    pub fn add(&mut self, other: &LossStats) {
        self.policy_loss += other.policy_loss;
        self.value_loss += other.value_loss;
        self.entropy += other.entropy;
        self.loss += other.loss;
        self.clip_fraction += other.clip_fraction;
        self.approx_kl += other.approx_kl;
        self.guide += other.guide;
    }

    /// These summed terms' means over `count` minibatches (themselves for
    /// none).
    pub fn mean(&self, count: u32) -> LossStats {
        let k = count.max(1) as f32;
        LossStats {
            policy_loss: self.policy_loss / k,
            value_loss: self.value_loss / k,
            entropy: self.entropy / k,
            loss: self.loss / k,
            clip_fraction: self.clip_fraction / k,
            approx_kl: self.approx_kl / k,
            guide: self.guide / k,
        }
    }
}

/// Computes the loss and writes `∂L/∂logits` and `∂L/∂values`.
pub fn ppo_loss(
    mb: &Minibatch<'_>,
    config: &LossConfig,
    d_logits: &mut [f32],
    d_values: &mut [f32],
) -> LossStats {
    let batch = mb.values.len();
    let n_actions = mb.logits.len() / batch;
    let inv_b = 1.0 / batch as f32;
    let (lo, hi) = (1.0 - config.clip_range, 1.0 + config.clip_range);
    let mut stats = LossStats::default();
    let mut probs = [0.0f32; 16];
    let mut log_probs = [0.0f32; 16];
    for i in 0..batch {
        let logits = &mb.logits[i * n_actions..(i + 1) * n_actions];
        log_softmax(logits, &mut log_probs[..n_actions]);
        for k in 0..n_actions {
            probs[k] = log_probs[k].exp();
        }
        let entropy: f32 = -(0..n_actions).map(|k| probs[k] * log_probs[k]).sum::<f32>();
        let a = usize::from(mb.actions[i]);
        let adv = mb.advantages[i];
        let log_ratio = log_probs[a] - mb.old_log_probs[i];
        let ratio = log_ratio.exp();
        let unclipped = ratio * adv;
        let clipped = ratio.clamp(lo, hi) * adv;
        stats.policy_loss -= unclipped.min(clipped) * inv_b;
        stats.entropy += entropy * inv_b;
        stats.approx_kl += (ratio - 1.0 - log_ratio) * inv_b;
        if (ratio - 1.0).abs() > config.clip_range {
            stats.clip_fraction += inv_b;
        }
        // ∂L_pg/∂ratio: the unclipped term carries the gradient when it is the
        // smaller one or the ratio is inside the clip range (where both agree).
        let inside = (lo..=hi).contains(&ratio);
        let d_ratio = if unclipped < clipped || inside {
            -adv * inv_b
        } else {
            0.0
        };
        let d_log_prob_a = d_ratio * ratio;
        let row = &mut d_logits[i * n_actions..(i + 1) * n_actions];
        for k in 0..n_actions {
            // ∂ log π_a / ∂z_k = δ_ak − π_k.
            let d_logp = d_log_prob_a * (f32::from(u8::from(k == a)) - probs[k]);
            // ∂(−c·H/B)/∂z_k = c/B · π_k (log π_k + H).
            let d_ent = config.ent_coef * inv_b * probs[k] * (log_probs[k] + entropy);
            row[k] = d_logp + d_ent;
        }
        let err = mb.values[i] - mb.returns[i];
        stats.value_loss += err * err * inv_b;
        d_values[i] = config.vf_coef * 2.0 * err * inv_b;
    }
    stats.loss =
        stats.policy_loss - config.ent_coef * stats.entropy + config.vf_coef * stats.value_loss;
    stats
}

/// Guidance towards advised actions: adds `coef/B · Σ −log π(T_i|s_i)` to
/// the loss, where `T_i` is the set of actions bitmask `advice[i]` names
/// (`0`: no advice, no term), and its gradient to `d_logits`; returns the
/// term's mean over the advised samples. With `q` the policy renormalised
/// on `T`, `∂/∂z_k = coef/B · (π_k − q_k)`.
pub fn guide_loss(logits: &[f32], advice: &[u8], coef: f32, d_logits: &mut [f32]) -> f32 {
    let batch = advice.len();
    let n_actions = logits.len() / batch.max(1);
    let inv_b = 1.0 / batch.max(1) as f32;
    let mut log_probs = [0.0f32; 16];
    let (mut total, mut advised) = (0.0f32, 0u32);
    for (i, &mask) in advice.iter().enumerate() {
        if mask == 0 {
            continue;
        }
        log_softmax(
            &logits[i * n_actions..(i + 1) * n_actions],
            &mut log_probs[..n_actions],
        );
        let on = |k: usize| mask & (1 << k) != 0;
        let p_t: f32 = (0..n_actions)
            .filter(|&k| on(k))
            .map(|k| log_probs[k].exp())
            .sum();
        total -= p_t.max(f32::MIN_POSITIVE).ln();
        advised += 1;
        let row = &mut d_logits[i * n_actions..(i + 1) * n_actions];
        for (k, d) in row.iter_mut().enumerate() {
            let p = log_probs[k].exp();
            let q = if on(k) {
                p / p_t.max(f32::MIN_POSITIVE)
            } else {
                0.0
            };
            *d += coef * inv_b * (p - q);
        }
    }
    if advised == 0 {
        0.0
    } else {
        total / advised as f32
    }
}

/// Numerically stable `log softmax`.
pub fn log_softmax(logits: &[f32], out: &mut [f32]) {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let sum: f32 = logits.iter().map(|&z| (z - max).exp()).sum();
    let log_sum = sum.ln() + max;
    for (o, &z) in out.iter_mut().zip(logits) {
        *o = z - log_sum;
    }
}

/// Normalises advantages in place: `(A − mean) / (std + 1e-8)` with the
/// unbiased standard deviation, as SB3 (for batches of more than one).
pub fn normalize(advantages: &mut [f32]) {
    let n = advantages.len();
    if n < 2 {
        return;
    }
    let mean = advantages.iter().sum::<f32>() / n as f32;
    let var = advantages
        .iter()
        .map(|a| (a - mean) * (a - mean))
        .sum::<f32>()
        / (n - 1) as f32;
    let scale = 1.0 / (var.sqrt() + 1e-8);
    for a in advantages {
        *a = (*a - mean) * scale;
    }
}

/// Scales `grads` so their global L2 norm is at most `max_norm`, as
/// `torch.nn.utils.clip_grad_norm_`; returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut [f32], max_norm: f32) -> f32 {
    let norm = grads.iter().map(|g| g * g).sum::<f32>().sqrt();
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        grads.iter_mut().for_each(|g| *g *= coef);
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_sample(ratio_target: f32, adv: f32) -> (LossStats, [f32; 2]) {
        // Two actions with logits (0, 0): π = 0.5 each, log π(0) = ln 0.5.
        let logits = [0.0, 0.0];
        let old = 0.5f32.ln() - ratio_target.ln();
        let mb = Minibatch {
            logits: &logits,
            values: &[0.0],
            actions: &[0],
            old_log_probs: &[old],
            advantages: &[adv],
            returns: &[0.0],
        };
        let config = LossConfig {
            clip_range: 0.2,
            ent_coef: 0.0,
            vf_coef: 0.5,
        };
        let mut d = [0.0; 2];
        let mut dv = [0.0];
        (ppo_loss(&mb, &config, &mut d, &mut dv), d)
    }

    #[test]
    fn the_guidance_gradient_matches_finite_differences() {
        let logits = [0.3f32, -0.2, 1.1, 0.0, 0.5, 0.5, -1.0, 2.0];
        let advice = [0b0101u8, 0b1000];
        let loss = |z: &[f32]| {
            let mut d = [0.0; 8];
            guide_loss(z, &advice, 1.0, &mut d)
        };
        let mut d = [0.0f32; 8];
        guide_loss(&logits, &advice, 0.5, &mut d);
        for k in 0..8 {
            let mut up = logits;
            let mut down = logits;
            up[k] += 1e-3;
            down[k] -= 1e-3;
            // The term is coef/B · Σ, the returned value the mean per advised
            // sample; here both samples are advised, so coef/B·Σ = coef·mean.
            let numeric = 0.5 * (loss(&up) - loss(&down)) / 2e-3;
            assert!((numeric - d[k]).abs() < 1e-3, "{k}: {numeric} vs {}", d[k]);
        }
        // No advice: no gradient, no loss.
        let mut none = [0.0f32; 8];
        assert_eq!(guide_loss(&logits, &[0, 0], 1.0, &mut none), 0.0);
        assert_eq!(none, [0.0; 8]);
    }

    #[test]
    fn ratio_clipping_stops_the_gradient_outside_the_trust_region() {
        // Positive advantage, ratio already above 1 + ε: clipped, no gradient.
        let (s, d) = one_sample(1.5, 1.0);
        assert!(
            (s.policy_loss + 1.2).abs() < 1e-5,
            "loss -min(1.5, 1.2) = -1.2"
        );
        assert_eq!(d, [0.0, 0.0]);
        assert_eq!(s.clip_fraction, 1.0);
        // Positive advantage, ratio below 1 − ε: the unclipped term is the
        // minimum, so the gradient flows (it pushes the probability up).
        let (s, d) = one_sample(0.5, 1.0);
        assert!((s.policy_loss + 0.5).abs() < 1e-5);
        assert!(d[0] < 0.0 && d[1] > 0.0, "{d:?}");
        // Negative advantage, ratio below 1 − ε: clipped, no gradient.
        let (s, d) = one_sample(0.5, -1.0);
        assert!(
            (s.policy_loss - 0.8).abs() < 1e-5,
            "loss -min(-0.5, -0.8) = 0.8"
        );
        assert_eq!(d, [0.0, 0.0]);
        // Inside the range the gradient is -A·ratio·(δ − π): here -1·1·(1 − 0.5).
        let (_, d) = one_sample(1.0, 1.0);
        assert!(
            (d[0] + 0.5).abs() < 1e-6 && (d[1] - 0.5).abs() < 1e-6,
            "{d:?}"
        );
    }

    #[test]
    fn entropy_bonus_gradient_flattens_the_policy() {
        let logits = [2.0, 0.0, -1.0, 0.5];
        let mb = Minibatch {
            logits: &logits,
            values: &[0.0],
            actions: &[0],
            old_log_probs: &[0.0],
            advantages: &[0.0],
            returns: &[0.0],
        };
        let config = LossConfig {
            clip_range: 0.2,
            ent_coef: 1.0,
            vf_coef: 0.0,
        };
        let mut d = [0.0; 4];
        let mut dv = [0.0];
        let s = ppo_loss(&mb, &config, &mut d, &mut dv);
        let mut lp = [0.0; 4];
        log_softmax(&logits, &mut lp);
        let h: f32 = -lp.iter().map(|l| l.exp() * l).sum::<f32>();
        assert!((s.entropy - h).abs() < 1e-6);
        assert!((s.loss + h).abs() < 1e-6, "the bonus lowers the loss by H");
        // Gradient descent lowers the largest logit and raises the smallest.
        assert!(d[0] > 0.0 && d[2] < 0.0, "{d:?}");
        // Numerical check of ∂(−H)/∂z.
        for k in 0..4 {
            let mut z = logits;
            z[k] += 1e-3;
            log_softmax(&z, &mut lp);
            let h2: f32 = -lp.iter().map(|l| l.exp() * l).sum::<f32>();
            let numeric = -(h2 - h) / 1e-3;
            assert!(
                (numeric - d[k]).abs() < 1e-3,
                "k={k}: {numeric} vs {}",
                d[k]
            );
        }
    }

    #[test]
    fn value_loss_and_its_gradient() {
        let mb = Minibatch {
            logits: &[0.0; 8],
            values: &[1.0, -2.0],
            actions: &[0, 1],
            old_log_probs: &[0.25f32.ln(); 2],
            advantages: &[0.0, 0.0],
            returns: &[3.0, -2.0],
        };
        let config = LossConfig {
            clip_range: 0.2,
            ent_coef: 0.0,
            vf_coef: 0.5,
        };
        let mut d = [0.0; 8];
        let mut dv = [0.0; 2];
        let s = ppo_loss(&mb, &config, &mut d, &mut dv);
        assert!((s.value_loss - 2.0).abs() < 1e-6, "mean(4, 0)");
        assert!((dv[0] + 1.0).abs() < 1e-6 && dv[1] == 0.0, "{dv:?}");
    }

    #[test]
    fn normalisation_and_clipping() {
        let mut a = [1.0, 2.0, 3.0];
        normalize(&mut a);
        assert!((a[0] + 1.0).abs() < 1e-6 && a[1].abs() < 1e-6 && (a[2] - 1.0).abs() < 1e-6);
        let mut g = [3.0, 4.0];
        assert_eq!(clip_grad_norm(&mut g, 0.5), 5.0);
        assert!((g[0] - 0.3).abs() < 1e-6 && (g[1] - 0.4).abs() < 1e-6);
        let mut small = [0.1, 0.1];
        clip_grad_norm(&mut small, 0.5);
        assert_eq!(small, [0.1, 0.1]);
    }
}
