//! Orthogonal initialisation, as `torch.nn.init.orthogonal_` and
//! Stable-Baselines3's actor-critic use it.

use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Fills `w` (`[rows × cols]` row-major) with a random (semi-)orthogonal
/// matrix scaled by `gain`: the Q of a Gaussian matrix's QR decomposition,
/// sign-corrected by R's diagonal so the distribution is uniform.
pub fn orthogonal<R: Rng + ?Sized>(
    w: &mut [f32],
    rows: usize,
    cols: usize,
    gain: f32,
    rng: &mut R,
) {
    assert_eq!(w.len(), rows * cols);
    // QR of the taller orientation; transpose back for wide matrices.
    let (tall, wide) = (rows.max(cols), rows.min(cols));
    let g = DMatrix::<f64>::from_fn(tall, wide, |_, _| StandardNormal.sample(rng));
    let qr = g.qr();
    let mut q = qr.q();
    let r = qr.r();
    for j in 0..wide {
        if r[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    for i in 0..rows {
        for j in 0..cols {
            let v = if rows >= cols { q[(i, j)] } else { q[(j, i)] };
            w[i * cols + j] = gain * v as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn gram(w: &[f32], rows: usize, cols: usize, by_rows: bool) -> Vec<f32> {
        let n = if by_rows { rows } else { cols };
        let mut g = vec![0.0; n * n];
        for a in 0..n {
            for b in 0..n {
                g[a * n + b] = if by_rows {
                    (0..cols).map(|k| w[a * cols + k] * w[b * cols + k]).sum()
                } else {
                    (0..rows).map(|k| w[k * cols + a] * w[k * cols + b]).sum()
                };
            }
        }
        g
    }

    #[test]
    fn rows_or_columns_are_orthonormal_times_the_gain() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        for (rows, cols, gain) in [(64, 40, 2f32.sqrt()), (4, 64, 0.01), (64, 64, 1.0)] {
            let mut w = vec![0.0; rows * cols];
            orthogonal(&mut w, rows, cols, gain, &mut rng);
            // The shorter side is orthonormal.
            let by_rows = rows <= cols;
            let g = gram(&w, rows, cols, by_rows);
            let n = rows.min(cols);
            for a in 0..n {
                for b in 0..n {
                    let want = if a == b { gain * gain } else { 0.0 };
                    assert!(
                        (g[a * n + b] - want).abs() < 1e-4,
                        "{rows}x{cols} ({a},{b})"
                    );
                }
            }
        }
    }
}
