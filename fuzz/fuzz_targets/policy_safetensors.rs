//! `LearnedPolicy::from_safetensors` (BC and DAgger `policy.safetensors`); a policy that loads must
//! also act without panicking.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(mut p) = mimic::policy::LearnedPolicy::from_safetensors(data) {
        let obs = vec![0.0f32; p.obs_dim()];
        let _ = mimic::policy::Policy::act(&mut p, &obs, &mut mimic::rng::split(0, "fuzz"));
    }
});
