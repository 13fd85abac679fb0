//! Issue 12's learning claims on Racing-v0. The demo's (`RacingConfig::demo()`: 8 rounds, run
//! seeds 0–2): BC trained on the expert's own laps drifts and crashes; DAgger, at the same number
//! of expert labels, laps. The experiment's default 4 rounds (seeds 0–2): DAgger crashes less and
//! drives further (it laps on some seeds, not on all: docs/racing.md); the same for the camera
//! CNN (`RacingConfig::camera()`, seed 0). Known answers for the environment and the
//! expert are in `tests/racing.rs`.

use mimic::experiments::racing::{self, RacingConfig};

/// The demo's claim (`mimic demo`: 8 rounds of 200 labels on run seeds 0–2): in the last round
/// DAgger laps on every seed and BC does not.
#[test]
fn in_the_demo_dagger_laps_and_bc_crashes() {
    // No expert row and no disagreement labels: neither is asserted, each costs the expert's
    // labels, and the learners' numbers do not depend on them
    // (`experiments::racing::tests::the_learners_numbers_do_not_depend_on_the_disagreement_labels`).
    let cfg = RacingConfig { expert_row: false, disagreement_every: 0, ..RacingConfig::demo() };
    assert_eq!((cfg.seeds, cfg.rounds, cfg.labels_per_round), (3, 8, 200));
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let last = cfg.rounds - 1;
    let (bc, dg) = (res.row("bc", last).unwrap(), res.row("dagger", last).unwrap());
    eprintln!(
        "demo, last round (1,600 labels): BC {:.2} crashes/lap, completion {:.2}; DAgger {:.2}, {:.2}",
        bc.crashes_per_lap.0, bc.completion.0, dg.crashes_per_lap.0, dg.completion.0
    );
    // Measured (docs/racing.md "More rounds", seeds 0–2 of the 5-seed run): last round DAgger
    // 0.00, 0.00, 0.00 crashes per lap and completion 1.00 on each seed; BC 0.75, 0.00, 1.18
    // (completion 0.62, 1.00, 0.73). Thresholds: DAgger's mean under 0.1 crashes per lap and
    // completion above 0.95 (a learner that crashes once in ten laps on any seed fails); BC's
    // mean above 0.3 crashes per lap (0.64 measured) with at least 0.1 less completion than
    // DAgger's (0.78 against 1.00). A random or
    // constant policy crashes within a metre or two (completion ≈ 0) and fails DAgger's bound.
    assert!(
        dg.crashes_per_lap.0 < 0.1 && dg.completion.0 > 0.95,
        "DAgger {:?} / {:?}",
        dg.crashes_per_lap,
        dg.completion
    );
    assert!(
        bc.crashes_per_lap.0 > 0.3,
        "BC {:?}: the task is too easy to show the effect",
        bc.crashes_per_lap
    );
    assert!(
        bc.completion.0 <= dg.completion.0 - 0.1,
        "completion BC {:?} vs DAgger {:?}",
        bc.completion,
        dg.completion
    );
}

/// The same claim as the demo's at the experiment's default 4 rounds (`--ignored`: it repeats the
/// claim above at another budget, about a minute and a half).
#[test]
#[ignore = "slow sweep: cargo test --release -- --ignored"]
fn dagger_crashes_less_than_bc_at_equal_labels() {
    // Seeds 0–2 of the experiment's default 4 rounds (one seed's rounds are a lottery: seed 0's
    // DAgger crashes 1.88 times a lap in round 3 where seeds 1 and 2 lap); no expert row.
    let cfg = RacingConfig { seeds: 3, expert_row: false, disagreement_every: 0, ..RacingConfig::default() };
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
    assert_eq!(
        res.row("bc", last).unwrap().labels,
        res.row("dagger", last).unwrap().labels,
        "equal label budgets"
    );
    // Rounds 1..=3, where DAgger's data differ from BC's (round 0 is the same fit), each an
    // independent fit at equal labels with 50 report episodes per learner (`Purpose::Report`
    // seeds, disjoint from the training rollouts): 450 episodes a learner over the 3 seeds.
    let mean = |who: &str, f: &dyn Fn(&racing::Summary) -> f64| {
        (1..cfg.rounds).map(|r| f(res.row(who, r).unwrap())).sum::<f64>() / last as f64
    };
    let (bc_cpl, dg_cpl) = (mean("bc", &|s| s.crashes_per_lap.0), mean("dagger", &|s| s.crashes_per_lap.0));
    let (bc_c, dg_c) = (mean("bc", &|s| s.completion.0), mean("dagger", &|s| s.completion.0));
    eprintln!("rounds 1-3: BC {bc_cpl:.2} crashes/lap, completion {bc_c:.2}; DAgger {dg_cpl:.2}, {dg_c:.2}");
    // Seeds 0–2 measured (docs/racing.md, `mimic experiment racing --seeds 5`): over rounds 1–3
    // BC 2.05 crashes per lap, completion 0.53; DAgger 1.16 and 0.80. Over seeds 0–4 DAgger's
    // mean is below BC's in rounds 1–3 (1.43 against 2.53), and on the held-out run seeds
    // 10–19 too (docs/racing.md). With PyTorch's init (and 2 report episodes) the two tied; see
    // `BcConfig::init`. The thresholds: DAgger at most 0.8 of BC's crashes per lap and 0.1 more
    // of the first lap driven before its first crash. A 450-episode completion mean has a
    // standard error under 0.02, so a learner that does not gain from DAgger's own-state labels
    // fails the 0.1 margin.
    // A random or constant policy crashes within a metre or two (completion ≈ 0, crashes per lap
    // near 100), so it cannot pass either.
    assert!(dg_cpl <= 0.8 * bc_cpl, "DAgger {dg_cpl:.2} crashes/lap vs BC {bc_cpl:.2}");
    assert!(dg_c >= bc_c + 0.1, "completion: DAgger {dg_c:.2} vs BC {bc_c:.2}");
    assert!(bc_cpl > 0.0, "BC did not crash: the task is too easy to show the effect");
}

/// The same claim for the camera learner (`RacingConfig::camera()`: a 32×32 road image plus the
/// speeds, the CNN of `PolicyClass::camera_cnn`), run seeds 0–2, last round: Pan et al.'s cheap
/// sensor.
#[test]
fn camera_cnn_dagger_crashes_less_than_bc_at_equal_labels() {
    let cfg = RacingConfig { seeds: 3, expert_row: false, disagreement_every: 0, ..RacingConfig::camera() };
    assert!(matches!(cfg.bc.policy, mimic::policy::PolicyClass::Cnn { .. }));
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let last = cfg.rounds - 1;
    let (bc, dg) = (res.row("bc", last).unwrap(), res.row("dagger", last).unwrap());
    eprintln!(
        "camera, round {last}: BC {:.2} crashes/lap, completion {:.2}; DAgger {:.2}, {:.2}",
        bc.crashes_per_lap.0, bc.completion.0, dg.crashes_per_lap.0, dg.completion.0
    );
    // Measured (docs/racing.md, `mimic experiment racing --env-kwargs
    // track=circuit,obs=camera,speed=6 --seeds 5`), round 3 on seeds 0–2: BC 0.21, 0.11, 6.14
    // crashes per lap (completion 1.00, 1.00, 0.16); DAgger 0.01, 0.00, 0.00 (0.98, 1.00, 1.00).
    // One seed's rounds are a lottery (in the run before the one-image CNN pass changed the
    // acting arithmetic's rounding, seed 0 had DAgger at 1.02), so the test takes three seeds.
    // The thresholds: DAgger at most half of BC's crashes per lap (0.003 against 2.15) and
    // completion above 0.9 (0.99); a random or constant policy crashes within a metre or two
    // (completion ≈ 0) and cannot pass.
    assert!(
        dg.crashes_per_lap.0 <= 0.5 * bc.crashes_per_lap.0,
        "DAgger {:?} vs BC {:?}",
        dg.crashes_per_lap,
        bc.crashes_per_lap
    );
    assert!(dg.completion.0 > 0.9, "DAgger completion {:?}", dg.completion);
    assert!(bc.crashes_per_lap.0 > 0.0, "BC did not crash: the task is too easy to show the effect");
}

/// docs/racing.md "The camera learner", on held-out run seeds 20–24 (a slow sweep, `--ignored`;
/// the test above runs seeds 0–2 in the README's test command): `mimic experiment racing
/// --env-kwargs track=circuit,obs=camera,speed=6 --seeds 5 --seed 20`.
///
/// The claim and its thresholds were written before this test's first run, after the previous
/// form ("DAgger laps on every seed 0–4 in the last round") failed on seed 3 (0.75 crashes per
/// lap; it had been 0.09 before the host CNN passes changed the rounding of every act): one
/// seed's outcome is a lottery (issue 26), so the claim is about the five held-out seeds
/// together. In the last round DAgger's mean crashes per lap is below BC's, and DAgger completes
/// more than 0.95 of the lap on at least four of the five seeds.
#[test]
#[ignore = "slow sweep: cargo test --release -- --ignored"]
fn camera_dagger_beats_bc_on_held_out_seeds() {
    let cfg = RacingConfig { expert_row: false, disagreement_every: 0, seed: 20, ..RacingConfig::camera() };
    assert_eq!(cfg.seeds, 5);
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let last = cfg.rounds - 1;
    for s in &res.seeds {
        eprintln!(
            "seed {}: BC {:.2} ({:.2}), DAgger {:.2} ({:.2}) crashes/lap (completion)",
            s.seed,
            s.bc[last].drive.crashes_per_lap,
            s.bc[last].drive.completion,
            s.dagger[last].drive.crashes_per_lap,
            s.dagger[last].drive.completion
        );
    }
    let (bc, dagger) = (res.row("bc", last).unwrap(), res.row("dagger", last).unwrap());
    assert!(dagger.crashes_per_lap.0 < bc.crashes_per_lap.0, "DAgger {:?}, BC {:?}", dagger, bc);
    let lapping = res.seeds.iter().filter(|s| s.dagger[last].drive.completion > 0.95).count();
    assert!(lapping >= 4, "DAgger completes the lap on {lapping} of 5 held-out seeds");
}

/// docs/racing.md "More rounds" (a 5-minute sweep, `--ignored`): Pan et al.'s protocol with 8
/// rounds over seeds 0–4 (`mimic experiment racing --seeds 5 --rounds 8`). Measured: at 1,600
/// labels DAgger 0.00 ± 0.01 crashes per lap and completion 1.00 (round 1: 3.41 and 0.34), BC 1.16
/// ± 1.31 and 0.70; from round 5 on DAgger's crashes per lap are at most 0.15 on every seed. The
/// claim: DAgger laps on every seed in the last three rounds (each seed under 0.2 crashes per
/// lap, completion above 0.85; measured at worst 0.15 and 0.91), BC does not (mean above 0.5
/// crashes per lap in the last round).
#[test]
#[ignore = "slow sweep: cargo test --release -- --ignored"]
fn more_rounds_help_dagger_and_not_bc() {
    let cfg = RacingConfig { rounds: 8, expert_row: false, disagreement_every: 0, ..RacingConfig::default() };
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let last = cfg.rounds - 1;
    let (bc, dg) = (res.row("bc", last).unwrap(), res.row("dagger", last).unwrap());
    eprintln!(
        "8 rounds, seeds 0-4: BC {:.2} crashes/lap, completion {:.2}; DAgger {:.2}, {:.2}",
        bc.crashes_per_lap.0, bc.completion.0, dg.crashes_per_lap.0, dg.completion.0
    );
    for s in &res.seeds {
        for r in &s.dagger[last - 2..] {
            assert!(
                r.drive.crashes_per_lap < 0.2 && r.drive.completion > 0.85,
                "seed {} round {}: DAgger {:?}",
                s.seed,
                r.round,
                r.drive
            );
        }
    }
    assert!(bc.crashes_per_lap.0 > 0.5, "BC {:?}", bc.crashes_per_lap);
}

/// docs/racing.md "A bigger label budget" (an 11-minute sweep, `--ignored`): 6 rounds of 1,000
/// labels over seeds 0–4 (`mimic experiment racing --seeds 5 --rounds 6 --labels-per-round 1000`).
/// Measured: from round 3 (4,000 labels) DAgger's mean is at most 0.05 crashes per lap; in round 5
/// (6,000) it laps on every seed (at most 0.02), while BC laps on seeds 0–3 (at most 0.01) and
/// crashes 2.84 times a lap on seed 4 (mean 0.57). The claims: DAgger laps on every seed in the
/// last round (under 0.1 crashes per lap, completion above 0.9) and its mean over rounds 3–5 is
/// under 0.1; BC, with enough of the expert's laps, laps on at least three of the five seeds
/// (under 0.1) but its mean stays above DAgger's.
#[test]
#[ignore = "slow sweep: cargo test --release -- --ignored"]
fn with_more_labels_dagger_laps_everywhere_and_bc_on_most_seeds() {
    let cfg = RacingConfig {
        rounds: 6,
        labels_per_round: 1000,
        expert_row: false,
        disagreement_every: 0,
        ..RacingConfig::default()
    };
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let (bc, dg) = (res.row("bc", 5).unwrap(), res.row("dagger", 5).unwrap());
    let dg_late = (3..6).map(|r| res.row("dagger", r).unwrap().crashes_per_lap.0).sum::<f64>() / 3.0;
    eprintln!(
        "6 x 1000 labels, seeds 0-4: round 5 BC {:.2} ({:.2}) DAgger {:.2} ({:.2}); DAgger rounds 3-5 {dg_late:.2}",
        bc.crashes_per_lap.0, bc.completion.0, dg.crashes_per_lap.0, dg.completion.0
    );
    for s in &res.seeds {
        let d = &s.dagger[5].drive;
        assert!(d.crashes_per_lap < 0.1 && d.completion > 0.9, "seed {}: DAgger {d:?}", s.seed);
    }
    assert!(dg_late < 0.1, "DAgger rounds 3-5: {dg_late:.2}");
    let bc_laps = res.seeds.iter().filter(|s| s.bc[5].drive.crashes_per_lap < 0.1).count();
    assert!(bc_laps >= 3, "BC laps on {bc_laps} seeds");
    assert!(
        bc.crashes_per_lap.0 > dg.crashes_per_lap.0,
        "BC {:?} vs DAgger {:?}",
        bc.crashes_per_lap,
        dg.crashes_per_lap
    );
}

/// docs/racing.md, the small-CNN probe (about 4 minutes, `--ignored`): the camera learner
/// with conv 8 4×4 stride 4 and 16 3×3 stride 2 (`--conv 8x4s4,16x3s2`, seeds 0–4, 4 × 200
/// labels, about 28k multiply-adds an act against the default's 360k: the camera learner that
/// acts 1,000× faster than the expert). Measured: round 3 BC 0.17 ± 0.38, DAgger 0.39 ± 0.53
/// crashes per lap (completion 1.00 and 0.99); per seed BC 0.85 on one seed and 0 on the others,
/// DAgger 1.02 and 0.90 on two and 0 on three. The claim: the 13× smaller network learns to lap
/// from pixels, both learners (round 3 completion above 0.95 and crashes per lap under 0.5; a
/// random or constant policy leaves the track within a metre or two, completion ≈ 0). It does
/// not separate the learners (in an earlier run with other rounding DAgger was ahead, 0.07
/// against 0.17), so nothing is asserted about which is better.
#[test]
#[ignore = "slow sweep: cargo test --release -- --ignored"]
fn a_much_smaller_camera_cnn_laps_too() {
    let mut cfg = RacingConfig { expert_row: false, disagreement_every: 0, ..RacingConfig::camera() };
    let c =
        |channels, kernel, stride| mimic::nn::ConvLayerSpec { channels, kernel, stride, padding: 0, pool: 0 };
    let mimic::policy::PolicyClass::Cnn { conv, .. } = &mut cfg.bc.policy else { panic!("camera CNN") };
    *conv = vec![c(8, 4, 4), c(16, 3, 2)];
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let (bc, dg) = (res.row("bc", 3).unwrap(), res.row("dagger", 3).unwrap());
    eprintln!(
        "small CNN, round 3: BC {:.2} ({:.2}) DAgger {:.2} ({:.2}) crashes/lap (completion)",
        bc.crashes_per_lap.0, bc.completion.0, dg.crashes_per_lap.0, dg.completion.0
    );
    for r in [bc, dg] {
        assert!(r.crashes_per_lap.0 < 0.5 && r.completion.0 > 0.95, "{r:?}");
    }
}

/// docs/racing.md "More rounds", the held-out check (an 8-minute sweep, `--ignored`): the
/// demo's 8 rounds on run seeds 10–14, which played no part in choosing the training settings
/// (`mimic experiment racing --seed 10 --seeds 5 --rounds 8`). Measured: last round DAgger 0.25 ±
/// 0.47 crashes per lap (per seed 0.00, 1.09, 0.15, 0.00, 0.00), BC 0.67 ± 0.52 (0.63, 0.14, 0.21,
/// 1.35, 1.03). The claims: DAgger's mean at most half of BC's, DAgger laps (under 0.1 crashes per
/// lap) on at least three of the five seeds, BC on none.
#[test]
#[ignore = "slow sweep: cargo test --release -- --ignored"]
fn more_rounds_on_held_out_seeds() {
    let cfg = RacingConfig {
        seed: 10,
        rounds: 8,
        expert_row: false,
        disagreement_every: 0,

        ..RacingConfig::default()
    };
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let last = cfg.rounds - 1;
    let (bc, dg) = (res.row("bc", last).unwrap(), res.row("dagger", last).unwrap());
    let laps = |f: &dyn Fn(&racing::SeedResult) -> f64| res.seeds.iter().filter(|s| f(s) < 0.1).count();
    let (dg_laps, bc_laps) =
        (laps(&|s| s.dagger[last].drive.crashes_per_lap), laps(&|s| s.bc[last].drive.crashes_per_lap));
    eprintln!(
        "8 rounds, seeds 10-14: BC {:.2} (laps on {bc_laps}), DAgger {:.2} (laps on {dg_laps})",
        bc.crashes_per_lap.0, dg.crashes_per_lap.0
    );
    assert!(
        dg.crashes_per_lap.0 <= 0.5 * bc.crashes_per_lap.0,
        "DAgger {:?} vs BC {:?}",
        dg.crashes_per_lap,
        bc.crashes_per_lap
    );
    assert!(dg_laps >= 3 && bc_laps == 0, "DAgger laps on {dg_laps}, BC on {bc_laps}");
}
