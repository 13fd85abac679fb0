//! Issue 12's learning claim on Racing-v0, on the demo's setting (`RacingConfig::demo()`, run
//! seeds 0–2): BC trained on the expert's own laps drifts and crashes; DAgger, at the same number
//! of expert labels, crashes less and drives further (it laps on some seeds, not on all:
//! docs/racing.md); the same for the camera CNN (`RacingConfig::camera()`, seed 0). Known answers for the environment and the
//! expert are in `tests/racing.rs`.

mod support;

use mimic::experiments::racing::{self, RacingConfig};

#[test]
fn dagger_crashes_less_than_bc_at_equal_labels() {
    // Seeds 0–2 of the demo's setting (one seed's rounds are a lottery: seed 0's DAgger crashes
    // 1.88 times a lap in round 3 where seeds 1 and 2 lap); no expert row (it is not what is
    // asserted, and it costs a label a step).
    let cfg = RacingConfig { seeds: 3, expert_row: false, ..RacingConfig::demo() };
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
/// speeds, the CNN of `PolicyClass::camera_cnn`), seed 0: Pan et al.'s cheap sensor.
#[test]
fn camera_cnn_dagger_crashes_less_than_bc_at_equal_labels() {
    let cfg = RacingConfig { seeds: 1, expert_row: false, ..RacingConfig::camera() };
    assert!(matches!(cfg.bc.policy, mimic::approx::policy::PolicyClass::Cnn { .. }));
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let last = cfg.rounds - 1;
    let mean = |who: &str, f: &dyn Fn(&racing::Summary) -> f64| {
        (1..cfg.rounds).map(|r| f(res.row(who, r).unwrap())).sum::<f64>() / last as f64
    };
    let (bc_cpl, dg_cpl) = (mean("bc", &|s| s.crashes_per_lap.0), mean("dagger", &|s| s.crashes_per_lap.0));
    let (bc_c, dg_c) = (mean("bc", &|s| s.completion.0), mean("dagger", &|s| s.completion.0));
    eprintln!(
        "camera, rounds 1-3: BC {bc_cpl:.2} crashes/lap, completion {bc_c:.2}; DAgger {dg_cpl:.2}, {dg_c:.2}"
    );
    // Seed 0 measured (docs/racing.md, `mimic experiment racing --env-kwargs
    // track=circuit,obs=camera,speed=6 --seeds 5`, regenerated after the one-row head pass):
    // over rounds 1–3 BC 7.75 crashes per lap, completion 0.15; DAgger 3.93 and 0.26 (the
    // completion margin is thin: 0.11 against the 0.1 asked; before the head change it was 0.18);
    // DAgger is below BC on both on every seed 0–4. The thresholds are the lidar test's (DAgger at
    // most 0.8 of BC's crashes per lap, 0.1 more completion): a random or constant policy
    // crashes within a metre or two and cannot pass.
    assert!(dg_cpl <= 0.8 * bc_cpl, "DAgger {dg_cpl:.2} crashes/lap vs BC {bc_cpl:.2}");
    assert!(dg_c >= bc_c + 0.1, "completion: DAgger {dg_c:.2} vs BC {bc_c:.2}");
    assert!(bc_cpl > 0.0, "BC did not crash: the task is too easy to show the effect");
}

/// docs/racing.md "More rounds" (a 6-minute sweep, `MIMIC_SLOW=1`): Pan et al.'s protocol with 8
/// rounds over seeds 0–4 (`mimic experiment racing --seeds 5 --rounds 8`). Measured: at 1,600
/// labels DAgger 1.42 crashes per lap and completion 0.62 (round 1: 0.30), BC 3.08 and 0.33. The
/// claim: more labels on the learner's own states help DAgger (completion up by at least 0.2 from
/// round 1, and below 0.6 of BC's crashes per lap at the end), more expert laps do not help BC
/// (its completion stays under 0.45 at the end).
#[test]
fn more_rounds_help_dagger_and_not_bc() {
    if !support::slow() {
        return;
    }
    let cfg = RacingConfig { rounds: 8, expert_row: false, ..RacingConfig::default() };
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let last = cfg.rounds - 1;
    let (bc, dg) = (res.row("bc", last).unwrap(), res.row("dagger", last).unwrap());
    let dg1 = res.row("dagger", 1).unwrap();
    eprintln!(
        "8 rounds, seeds 0-4: BC {:.2} crashes/lap, completion {:.2}; DAgger {:.2}, {:.2} (round 1: {:.2})",
        bc.crashes_per_lap.0, bc.completion.0, dg.crashes_per_lap.0, dg.completion.0, dg1.completion.0
    );
    assert!(
        dg.completion.0 >= dg1.completion.0 + 0.2,
        "DAgger completion {:?} vs round 1 {:?}",
        dg.completion,
        dg1.completion
    );
    assert!(
        dg.crashes_per_lap.0 <= 0.6 * bc.crashes_per_lap.0,
        "DAgger {:?} vs BC {:?}",
        dg.crashes_per_lap,
        bc.crashes_per_lap
    );
    assert!(bc.completion.0 < 0.45, "BC completion {:?}", bc.completion);
}

/// docs/racing.md "A bigger label budget" (a 10-minute sweep, `MIMIC_SLOW=1`): 6 rounds of 1,000
/// labels over seeds 0–4 (`mimic experiment racing --seeds 5 --rounds 6 --labels-per-round 1000`).
/// Measured: at 3,000 labels (round 2) DAgger 0.51 crashes per lap, BC 5.20; at 6,000 (round 5)
/// BC 0.07 and completion 0.94, DAgger 0.74. The claims: DAgger gets there on fewer labels (at
/// most 0.3 of BC's crashes per lap in round 2), and BC catches up and laps with enough of the
/// expert's laps (under 0.3 crashes per lap and completion above 0.85 in the last round, below
/// DAgger's crashes). A policy that does not drive cannot pass the last two.
#[test]
fn with_more_labels_bc_catches_up_on_lidar() {
    if !support::slow() {
        return;
    }
    let cfg =
        RacingConfig { rounds: 6, labels_per_round: 1000, expert_row: false, ..RacingConfig::default() };
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let (bc2, dg2) = (res.row("bc", 2).unwrap(), res.row("dagger", 2).unwrap());
    let (bc, dg) = (res.row("bc", 5).unwrap(), res.row("dagger", 5).unwrap());
    eprintln!(
        "6 x 1000 labels, seeds 0-4: round 2 BC {:.2} DAgger {:.2} crashes/lap; round 5 BC {:.2} ({:.2}) DAgger {:.2} ({:.2})",
        bc2.crashes_per_lap.0, dg2.crashes_per_lap.0, bc.crashes_per_lap.0, bc.completion.0,
        dg.crashes_per_lap.0, dg.completion.0
    );
    assert!(
        dg2.crashes_per_lap.0 <= 0.3 * bc2.crashes_per_lap.0,
        "round 2: DAgger {:?} vs BC {:?}",
        dg2.crashes_per_lap,
        bc2.crashes_per_lap
    );
    assert!(
        bc.crashes_per_lap.0 < 0.3 && bc.completion.0 > 0.85,
        "BC last round {:?} / {:?}",
        bc.crashes_per_lap,
        bc.completion
    );
    assert!(
        bc.crashes_per_lap.0 < dg.crashes_per_lap.0,
        "BC {:?} vs DAgger {:?}",
        bc.crashes_per_lap,
        dg.crashes_per_lap
    );
}

/// docs/racing.md, the small-CNN probe (about 4 minutes, `MIMIC_SLOW=1`): the camera learner
/// with conv 8 4×4 stride 4 and 16 3×3 stride 2 (`--conv 8x4s4,16x3s2`, seeds 0–4, 4 × 200
/// labels). Measured: round 3 BC 5.18, DAgger 4.86 crashes per lap (the default CNN: 7.36, 3.38).
/// The claim, that it learns worse and the lecture's gap closes: DAgger's round-3 crashes per
/// lap above 4 (the default's 3.38) and above 0.8 of BC's (the margin the default's test asks).
#[test]
fn a_much_smaller_camera_cnn_learns_worse() {
    if !support::slow() {
        return;
    }
    let mut cfg = RacingConfig { expert_row: false, ..RacingConfig::camera() };
    let c = |channels, kernel, stride| mimic::approx::nn::ConvLayerSpec {
        channels,
        kernel,
        stride,
        padding: 0,
        pool: 0,
    };
    let mimic::approx::policy::PolicyClass::Cnn { conv, .. } = &mut cfg.bc.policy else {
        panic!("camera CNN")
    };
    *conv = vec![c(8, 4, 4), c(16, 3, 2)];
    let res = racing::run(&cfg, |_, _, _| {}).unwrap();
    let (bc, dg) = (res.row("bc", 3).unwrap(), res.row("dagger", 3).unwrap());
    eprintln!(
        "small CNN, round 3: BC {:.2} DAgger {:.2} crashes/lap",
        bc.crashes_per_lap.0, dg.crashes_per_lap.0
    );
    assert!(dg.crashes_per_lap.0 > 4.0, "DAgger {:?}", dg.crashes_per_lap);
    assert!(
        dg.crashes_per_lap.0 > 0.8 * bc.crashes_per_lap.0,
        "DAgger {:?} vs BC {:?}",
        dg.crashes_per_lap,
        bc.crashes_per_lap
    );
}
