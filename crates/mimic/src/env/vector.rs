//! Vector environments: N copies stepped together.
