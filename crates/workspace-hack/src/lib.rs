//! No code: this crate only enables features of shared dependencies (see its Cargo.toml), so the
//! README's demo command, its test command and `pip install ./crates/mimic-py` build one set of
//! dependencies.
#![no_std]
