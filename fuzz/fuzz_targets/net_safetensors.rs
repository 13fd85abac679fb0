//! `load_net_bytes` (DQN/FQI/online-Q `model.safetensors`, `best.safetensors`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = mimic::nn::load_net_bytes(data);
});
