//! [`BatchRegressor`] is the one trait of fitted Q-iteration's supervised step: fit a
//! single-output model on `n` rows `(x_i, y_i)`, predict on rows. It is implemented by the
//! neural regressor ([`NeuralRegressor`]: a one-output [`Regressor`] with its [`FitConfig`]), by
//! the tree ensembles of [`crate::value::trees`] (extra-trees, random forest), by k-nearest
//! neighbours ([`crate::value::knn`]) and by Gordon's kernel averager ([`crate::value::kernel`]).

use crate::nn::{FitConfig, Model, NnError, Regressor, Targets};
use crate::rng::Rng;

/// A supervised single-output regressor on flat `f32` rows: FQI's "fit Q on (x, y)" step.
///
/// `fit_rows` replaces whatever the model knew with a fit on the `n` rows of `x` (row-major,
/// `n × d`) and targets `y` (`n`); all randomness comes from `rng`, so a fit is a function of the
/// data and the generator's state. `predict_one` is the allocation-free path (one row, e.g. one
/// greedy action per env step); `predict_rows` predicts a batch (FQI's `max_a Q(s', a)`).
///
/// ```
/// use mimic::value::regressor::BatchRegressor;
/// use mimic::value::trees::{Forest, ForestConfig};
/// let x: Vec<f32> = (0..100).map(|i| i as f32 / 100.0).collect();
/// let y: Vec<f32> = x.iter().map(|&v| if v < 0.5 { -1.0 } else { 1.0 }).collect();
/// let mut f = Forest::new(ForestConfig { n_trees: 5, ..ForestConfig::extra_trees() });
/// f.fit_rows(&x, 100, &y, &mut mimic::rng::split(0, "doc")).unwrap();
/// assert_eq!(f.predict_one(&[0.1]), -1.0);
/// assert_eq!(f.predict_one(&[0.9]), 1.0);
/// ```
pub trait BatchRegressor: Send {
    /// Width `d` of an input row (0 before the first fit for regressors that learn it).
    fn input_dim(&self) -> usize;
    /// Fit on `n` rows `x` (`n × d`, row-major) with targets `y` (`n`).
    fn fit_rows(&mut self, x: &[f32], n: usize, y: &[f32], rng: &mut Rng) -> Result<(), NnError>;
    /// The prediction for one row (no allocation).
    fn predict_one(&self, x: &[f32]) -> f32;
    /// Predictions for `n` rows into `out` (`n`); the default loops over [`predict_one`](Self::predict_one).
    fn predict_rows(&self, x: &[f32], n: usize, out: &mut [f32]) -> Result<(), NnError> {
        let d = self.input_dim();
        crate::nn::check_len("input rows", x.len(), n * d)?;
        crate::nn::check_len("predictions", out.len(), n)?;
        for (o, row) in out.iter_mut().zip(x.chunks_exact(d.max(1))) {
            *o = self.predict_one(row);
        }
        Ok(())
    }
}

/// Check the shapes of a `fit_rows` call and that every target is finite.
pub(crate) fn check_fit_rows(x: &[f32], n: usize, d: usize, y: &[f32]) -> Result<(), NnError> {
    if n == 0 {
        return Err(NnError::Config { name: "rows", value: "0".into(), why: "a fit needs at least one row" });
    }
    crate::nn::check_len("input rows", x.len(), n * d)?;
    crate::nn::check_len("targets", y.len(), n)?;
    if let Some(v) = y.iter().chain(x.iter()).find(|v| !v.is_finite()) {
        return Err(NnError::NonFinite { loss: *v });
    }
    Ok(())
}

/// The neural regressor behind [`BatchRegressor`]: a one-output [`Regressor`] and the
/// [`FitConfig`] each `fit_rows` runs (continuing from the current parameters, as FQI's
/// network does between iterations).
#[derive(Clone, Debug)]
pub struct NeuralRegressor<M> {
    /// The model, loss and optimizer.
    pub regressor: Regressor<M>,
    /// The epochs, batch size and step size of each fit.
    pub fit: FitConfig,
}

impl<M: Model + Send> BatchRegressor for NeuralRegressor<M> {
    fn input_dim(&self) -> usize {
        self.regressor.model().input_dim()
    }
    fn fit_rows(&mut self, x: &[f32], n: usize, y: &[f32], rng: &mut Rng) -> Result<(), NnError> {
        if self.regressor.model().output_dim() != 1 {
            return Err(NnError::Config {
                name: "output_dim",
                value: self.regressor.model().output_dim().to_string(),
                why: "a BatchRegressor has one output",
            });
        }
        check_fit_rows(x, n, self.input_dim(), y)?;
        self.regressor.fit(x, n, &Targets::Values(y), &self.fit, rng, |_| {})?;
        Ok(())
    }
    fn predict_one(&self, x: &[f32]) -> f32 {
        let mut o = [0.0f32];
        self.regressor.model().predict_one(x, &mut o);
        o[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{LinearModel, Loss, OptimizerConfig};

    #[test]
    fn neural_regressor_fits_through_the_batch_trait() {
        // y = 3x − 1 on [−1, 1] with a linear model: the trait's fit reaches the coefficients.
        let x: Vec<f32> = (0..200).map(|i| i as f32 / 100.0 - 1.0).collect();
        let y: Vec<f32> = x.iter().map(|&v| 3.0 * v - 1.0).collect();
        let reg = Regressor::new(LinearModel::zeros(1, 1).unwrap(), Loss::Mse, OptimizerConfig::adam(), 0.05)
            .unwrap();
        let fit = FitConfig { epochs: 300, batch_size: 50, learning_rate: 0.05, ..FitConfig::default() };
        let mut nr = NeuralRegressor { regressor: reg, fit };
        nr.fit_rows(&x, 200, &y, &mut crate::rng::split(0, "t")).unwrap();
        assert!((nr.predict_one(&[0.5]) - 0.5).abs() < 1e-2, "{}", nr.predict_one(&[0.5]));
        let mut out = vec![0.0; 2];
        nr.predict_rows(&[0.0, 1.0], 2, &mut out).unwrap();
        assert!((out[0] + 1.0).abs() < 1e-2 && (out[1] - 2.0).abs() < 1e-2, "{out:?}");
        assert!(nr.fit_rows(&x, 200, &y[..10], &mut crate::rng::split(0, "t")).is_err());
    }
}
