//! `load_weights_bytes` (tabular and linear value runs' `weights.safetensors`) for FrozenLake.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let env = mimic::envs::make("FrozenLake-v1").unwrap();
    let _ = mimic::value::weights::load_weights_bytes(data, "weights.safetensors", env.spec());
});
