//! The contract test: `check_env` over every built-in environment.

use mimic::env::check::{check_env, CheckConfig};
use mimic::envs::{make, registry};

#[test]
fn every_builtin_environment_satisfies_the_contract() {
    let ids: Vec<&str> = registry().map(|e| e.id).collect();
    // The classic-control five and the tabular MDPs must all be registered.
    for want in [
        "CartPole-v1",
        "MountainCar-v0",
        "MountainCarContinuous-v0",
        "Acrobot-v1",
        "Pendulum-v1",
        "FrozenLake-v1",
        "FrozenLake8x8-v1",
        "CliffWalking-v0",
        "DistributionShift-v0",
        "Obstacle2D-v0",
        "Obstacle2DGap-v0",
        "MultiRoute-v0",
        "Cue-v0",
    ] {
        assert!(ids.contains(&want), "{want} is not registered; registry has {ids:?}");
    }
    for entry in registry() {
        for seed in [0, 1] {
            let report = check_env(&entry.make, &CheckConfig { seed, ..CheckConfig::default() })
                .unwrap_or_else(|e| panic!("{e}"));
            assert!(report.episodes <= CheckConfig::default().steps, "{}: {report:?}", entry.id);
        }
    }
}

#[test]
fn unknown_id_lists_the_known_ones() {
    let err = make("CartPole-v0").err().expect("CartPole-v0 is not registered").to_string();
    assert!(err.contains("unknown environment id 'CartPole-v0'"), "{err}");
    assert!(err.contains("CartPole-v1") && err.contains("FrozenLake-v1"), "{err}");
}
