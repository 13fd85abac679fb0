//! Issue 12's learning claim on Racing-v0, on the demo's setting (`RacingConfig::demo()`, seed 0):
//! BC trained on the expert's own laps drifts and crashes; DAgger, at the same number of expert
//! labels, laps. Known answers for the environment and the expert are in `tests/racing.rs`.

use mimic::experiments::racing::{self, RacingConfig};

#[test]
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
    // BC crashes on every report episode of this setting (a random policy crashes too, so the
    // assertion is on DAgger): DAgger at the same labels must crash at most half as often per lap
    // and drive at least 0.9 of a lap before any crash. A random or a BC-like policy fails both.
    assert!(
        dg.crashes_per_lap.0 <= 0.5 * bc.crashes_per_lap.0,
        "DAgger {:.2} crashes/lap vs BC {:.2}",
        dg.crashes_per_lap.0,
        bc.crashes_per_lap.0
    );
    assert!(dg.completion.0 >= 0.9, "DAgger completion {:.2}", dg.completion.0);
    assert!(bc.crashes_per_lap.0 > 0.0, "BC did not crash: the task is too easy to show the effect");
}
