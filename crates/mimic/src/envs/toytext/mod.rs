//! Tabular environments with their full model.

use super::Registered;

/// Registry entries of the tabular environments.
pub(super) const ENTRIES: &[Registered] = &[];
