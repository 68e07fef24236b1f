//! Pure output decoders: grids, argmax / argmin, softmax, mixtures.
//! Ties resolve to the first index, as ONNX ArgMax/ArgMin and numpy do.

use serde::Serialize;

/// `linspace(min, max, n)` in radians, as numpy computes it and rounds to f32.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Grid {
    pub min: f64,
    pub max: f64,
    pub n: usize,
}

impl Grid {
    /// The `i`-th grid point, `float32(numpy.linspace(min, max, n))[i]`.
    pub fn value(&self, i: usize) -> f32 {
        if self.n < 2 {
            return self.min as f32;
        }
        if i + 1 == self.n {
            return self.max as f32;
        }
        let step = (self.max - self.min) / (self.n - 1) as f64;
        (i as f64 * step + self.min) as f32
    }
}

/// Index of the first non-finite value, if any.
pub fn first_non_finite(values: &[f32]) -> Option<usize> {
    values.iter().position(|v| !v.is_finite())
}

/// Index of the largest value (first on ties); `None` if empty.
pub fn argmax(values: &[f32]) -> Option<usize> {
    let mut best: Option<(usize, f32)> = None;
    for (i, &v) in values.iter().enumerate() {
        match best {
            Some((_, b)) if v <= b => {}
            _ => best = Some((i, v)),
        }
    }
    best.map(|(i, _)| i)
}

/// Index of the smallest value (first on ties); `None` if empty.
pub fn argmin(values: &[f32]) -> Option<usize> {
    let mut best: Option<(usize, f32)> = None;
    for (i, &v) in values.iter().enumerate() {
        match best {
            Some((_, b)) if v >= b => {}
            _ => best = Some((i, v)),
        }
    }
    best.map(|(i, _)| i)
}

/// Numerically stable softmax of `logits` into `out` (same length).
pub fn softmax_into(logits: &[f32], out: &mut [f32]) {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mut sum = 0f64;
    for (o, &l) in out.iter_mut().zip(logits) {
        let e = (l - max).exp();
        *o = e;
        sum += e as f64;
    }
    let inv = (1.0 / sum) as f32;
    for o in out.iter_mut() {
        *o *= inv;
    }
}

/// Classification: the grid value at the argmax of the logits.
pub fn classification_angle(grid: &Grid, logits: &[f32]) -> Option<f32> {
    argmax(logits).map(|i| grid.value(i))
}

/// EBM: the grid value at the argmin of the energies.
pub fn ebm_angle(grid: &Grid, energies: &[f32]) -> Option<f32> {
    argmin(energies).map(|i| grid.value(i))
}

/// MDN: the mean of the component with the largest weight.
pub fn mdn_angle(weights: &[f32], means: &[f32]) -> Option<f32> {
    argmax(weights).and_then(|i| means.get(i).copied())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GRID: Grid = Grid {
        min: -4.5,
        max: 4.5,
        n: 512,
    };

    #[test]
    fn grid_matches_numpy_linspace_endpoints_and_step() {
        assert_eq!(GRID.value(0), -4.5);
        assert_eq!(GRID.value(511), 4.5);
        // numpy: float32(linspace(-4.5, 4.5, 512))[256] = 0.0088062622
        assert!((GRID.value(256) - 0.008_806_262).abs() < 1e-9);
        assert_eq!(GRID.value(1), (9.0f64 / 511.0 - 4.5) as f32);
    }

    #[test]
    fn ties_take_the_first_index() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 2.0]), Some(1));
        assert_eq!(argmin(&[1.0, 0.0, 0.0, 2.0]), Some(1));
        assert_eq!(argmax(&[]), None);
        assert_eq!(argmin(&[-1.0]), Some(0));
    }

    #[test]
    fn decoders_pick_the_right_grid_point() {
        let mut logits = vec![0.0f32; 512];
        logits[300] = 5.0;
        assert_eq!(classification_angle(&GRID, &logits), Some(GRID.value(300)));
        let mut energies = vec![1.0f32; 512];
        energies[10] = -2.0;
        assert_eq!(ebm_angle(&GRID, &energies), Some(GRID.value(10)));
        assert_eq!(mdn_angle(&[0.1, 0.6, 0.3], &[-1.0, 0.25, 2.0]), Some(0.25));
    }

    #[test]
    fn softmax_sums_to_one_and_is_stable() {
        let logits = [1000.0f32, 1001.0, 999.0];
        let mut p = [0f32; 3];
        softmax_into(&logits, &mut p);
        let s: f32 = p.iter().sum();
        assert!((s - 1.0).abs() < 1e-6);
        assert!(p[1] > p[0] && p[0] > p[2]);
        assert!((p[1] - 0.665_240_9).abs() < 1e-6);
        assert_eq!(first_non_finite(&[0.0, f32::NAN]), Some(1));
        assert_eq!(first_non_finite(&p), None);
    }
}
