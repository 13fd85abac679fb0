//! Online learning: Follow-the-Regularized-Leader, online gradient descent, regret.
