//! Issue 12's learning claim on Racing-v0, on the demo's setting (`RacingConfig::demo()`, seed 0):
//! BC trained on the expert's own laps drifts and crashes; DAgger, at the same number of expert
//! labels, laps. Known answers for the environment and the expert are in `tests/racing.rs`.

use mimic::experiments::racing::{self, RacingConfig};

#[test]
#[ignore = "open (issue 12): held on the old BC MLP (seed 0: DAgger 1.47 vs BC 6.49 crashes/lap) but not \
            on the shared NN stack (seed 0: DAgger 5.64 vs BC 3.26; 5 seeds 2.45 vs 2.32); see docs/racing.md"]
fn dagger_crashes_less_than_bc_at_equal_labels() {
    // Seed 0 of the demo's setting; no expert row (it is not what is asserted, and it costs
    // ~30 ms a label).
    let cfg = RacingConfig { expert_row: false, ..RacingConfig::demo() };
    let res = racing::run(&cfg, |seed, b, d| {
        eprintln!(
            "seed {seed} round {} labels {}: BC crashes/lap {:.2} completion {:.2} | DAgger {:.2} {:.2}",
            b.round,
            b.labels,
            b.drive.crashes_per_lap,
            b.drive.completion,
            d.drive.crashes_per_lap,
            d.drive.completion
        )
    })
    .unwrap();
    let last = cfg.rounds - 1;
    let bc = res.row("bc", last).unwrap();
    let dg = res.row("dagger", last).unwrap();
    assert_eq!(bc.labels, dg.labels, "equal label budgets");
    // Seed 0 measured (docs/racing.md): BC 6.5 crashes per lap, completion 0.15; DAgger 1.5 and
    // 0.68. The thresholds leave room on both and still fail a learner that does not gain from
    // DAgger's own-state labels: DAgger must crash at most half as often per lap as BC and drive
    // at least 0.3 of a lap further before its first crash. A random policy crashes within a
    // metre or two (completion ≈ 0), so it cannot pass the completion margin either.
    assert!(
        dg.crashes_per_lap.0 <= 0.5 * bc.crashes_per_lap.0,
        "DAgger {:.2} crashes/lap vs BC {:.2}",
        dg.crashes_per_lap.0,
        bc.crashes_per_lap.0
    );
    assert!(
        dg.completion.0 >= bc.completion.0 + 0.3,
        "completion: DAgger {:.2} vs BC {:.2}",
        dg.completion.0,
        bc.completion.0
    );
    assert!(bc.crashes_per_lap.0 > 0.0, "BC did not crash: the task is too easy to show the effect");
}
