//! `LearnedPolicy::from_json` (`policy.json`, `best_policy.json`); a policy that loads must also act.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(mut p) = mimic::policy::LearnedPolicy::from_json(text) {
        let obs = vec![0.0f32; p.obs_dim()];
        let _ = mimic::policy::Policy::act(&mut p, &obs, &mut mimic::rng::split(0, "fuzz"));
    }
});
