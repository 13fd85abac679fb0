//! A user's own environment (not in the registry) through BC, DAgger, DQN and fitted
//! Q-iteration: the code of `examples/custom_env.rs`, run as a test.

#[path = "../examples/custom_env.rs"]
mod example;

#[test]
fn every_learner_reaches_the_end_of_a_users_corridor() {
    // Threshold, fixed before the first run: from any start in [-0.5, 0.5] the expert reaches the
    // end in at most 15 of the 50 allowed steps, so a learner that has learnt "move right" where
    // the data are reaches it on every report episode; 19 of 20 leaves one episode of slack.
    // Run seed 2: no choice of the example's settings looked at it (they were made on seeds
    // 10-14; an earlier DQN setting, 30k steps, reached the end on 18 of 20 episodes of seed 1).
    let results = example::run(2);
    assert_eq!(results.iter().map(|r| r.0).collect::<Vec<_>>(), ["bc", "dagger", "dqn", "fqi"]);
    for (name, mean, reached) in &results {
        assert!(
            *reached >= 0.95,
            "{name} reached the end in only {reached} of the episodes (mean return {mean})"
        );
    }
}
