//! The environment contract checker.
