//! The contract test: `check_env` over every built-in environment.

use mimic::env::check::{check_env, CheckConfig};
use mimic::envs::{make, make_with, registry};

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
fn racing_variants_satisfy_the_contract() {
    // Racing-v0 (oval, lidar, continuous) is in the registry above; its kwarg variants here.
    for kw in [
        "track=circuit,obs=camera",
        "obs=state,actions=discrete",
        "track=circuit,obs=lidar,beams=8,camera=64,control_hz=50,physics_hz=200",
    ] {
        let kwargs = kw.parse().unwrap();
        let make = || make_with("Racing-v0", &kwargs).unwrap();
        check_env(&make, &CheckConfig::default()).unwrap_or_else(|e| panic!("{kw}: {e}"));
    }
    let err = make_with("CartPole-v1", &"obs=camera".parse().unwrap()).err().unwrap().to_string();
    assert!(err.contains("CartPole-v1 takes no kwargs") && err.contains("Racing-v0"), "{err}");
}

#[test]
fn unknown_id_lists_the_known_ones() {
    let err = make("CartPole-v0").err().expect("CartPole-v0 is not registered").to_string();
    assert!(err.contains("unknown environment id 'CartPole-v0'"), "{err}");
    assert!(err.contains("CartPole-v1") && err.contains("FrozenLake-v1"), "{err}");
}
