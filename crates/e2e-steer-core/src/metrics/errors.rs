//! Off-policy error statistics: MAE and RMSE of predicted against recorded
//! steering-wheel angle, accumulated without storing the series.

/// Running sums for MAE / RMSE / max absolute error.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorStats {
    n: u64,
    sum_abs: f64,
    sum_sq: f64,
    max_abs: f64,
}

impl ErrorStats {
    /// Adds one (prediction, truth) pair; non-finite pairs are skipped.
    pub fn push(&mut self, predicted: f64, truth: f64) {
        let e = predicted - truth;
        if !e.is_finite() {
            return;
        }
        self.n += 1;
        self.sum_abs += e.abs();
        self.sum_sq += e * e;
        self.max_abs = self.max_abs.max(e.abs());
    }

    pub fn count(&self) -> u64 {
        self.n
    }
    pub fn mae(&self) -> Option<f64> {
        (self.n > 0).then(|| self.sum_abs / self.n as f64)
    }
    pub fn rmse(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sum_sq / self.n as f64).sqrt())
    }
    pub fn max_abs(&self) -> Option<f64> {
        (self.n > 0).then_some(self.max_abs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values() {
        let mut s = ErrorStats::default();
        for (p, t) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 2.0), (f64::NAN, 0.0)] {
            s.push(p, t);
        }
        assert_eq!(s.count(), 3);
        assert!((s.mae().unwrap() - 4.0 / 3.0).abs() < 1e-12);
        assert!((s.rmse().unwrap() - 2.0f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.max_abs(), Some(2.0));
        assert_eq!(ErrorStats::default().mae(), None);
    }
}
