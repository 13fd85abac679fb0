//! Classic control, exact to Gymnasium 1.x.

use super::Registered;

/// Registry entries of the classic-control environments.
pub(super) const ENTRIES: &[Registered] = &[];

/// The scripted controller for a classic-control env id, if there is one.
pub fn heuristic(_id: &str) -> Option<Box<dyn crate::policy::Policy>> {
    None
}
