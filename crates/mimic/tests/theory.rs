//! The lecture's claims, checked: distribution shift (exact and Monte-Carlo), compounding error
//! (BC's O(εT²) against DAgger's O(εT)) and DAgger's no-regret (exact with the tabular learner on
//! Tightrope-v0, and through the main DAgger trainer on CartPole-v1).
//!
//! Reduced grids with fixed seeds (seconds), and the compounding-error experiment at its default
//! settings (about 8 s in release), all in the README's test command.

use mimic::env::check::{check_env, CheckConfig};
use mimic::envs::toytext::Tightrope;
use mimic::experiments::compounding_error::{self, CompoundingErrorConfig};
use mimic::experiments::dagger_regret::{self, DaggerRegretConfig};
use mimic::experiments::distribution_shift::{self, DistributionShiftConfig};

#[test]
fn distribution_shift_exact_numbers_are_the_lecture_s() {
    let cfg = DistributionShiftConfig::quick();
    let r = distribution_shift::run(&cfg, &mut |_, _| {}).unwrap();
    assert_eq!(r.cells.len(), 4);
    for c in &r.cells {
        let (e, g) = (c.epsilon, c.gamma);
        // E_{s∼d^{π*}_{s0}} 1(π̂(s) ≠ π*(s)) = ε
        assert!((c.error_exact - e).abs() < 1e-9, "ε={e} γ={g}: error {}", c.error_exact);
        // V^{π̂}(s0) = γ/(1−γ) − εγ/(1−γ)², V* = γ/(1−γ), gap = εγ/(1−γ)²
        assert!((c.value_exact - (g / (1.0 - g) - e * g / (1.0 - g).powi(2))).abs() < 1e-9, "{c:?}");
        assert!((c.v_star - g / (1.0 - g)).abs() < 1e-9, "{c:?}");
        assert!((c.gap_exact - e * g / (1.0 - g).powi(2)).abs() < 1e-9, "{c:?}");
    }
}

#[test]
fn distribution_shift_monte_carlo_agrees_within_its_interval() {
    // Seed 0 of the quick grid; the intervals are 99% (z = 2.576), so each check is a 1% event:
    // the fixed seed makes the outcome deterministic.
    let cfg = DistributionShiftConfig { seed: 0, ..DistributionShiftConfig::quick() };
    let r = distribution_shift::run(&cfg, &mut |_, _| {}).unwrap();
    for c in &r.cells {
        assert!(
            c.error_in_ci,
            "error: exact {} not in {:?} (ε={}, γ={})",
            c.error_exact, c.error_ci, c.epsilon, c.gamma
        );
        assert!(
            c.value_in_ci,
            "value: exact {} not in {:?} (ε={}, γ={})",
            c.value_exact, c.value_ci, c.epsilon, c.gamma
        );
        // The intervals are not vacuous: narrower than the quantity's whole range.
        assert!(c.error_ci[1] - c.error_ci[0] < 0.1, "{c:?}");
        assert!(c.value_ci[1] - c.value_ci[0] < 0.5 * c.v_star, "{c:?}");
    }
    // Same seed, same numbers.
    assert_eq!(r, distribution_shift::run(&cfg, &mut |_, _| {}).unwrap());
}

#[test]
fn behavior_cloning_never_sees_s2() {
    let r = distribution_shift::run(&DistributionShiftConfig::quick(), &mut |_, _| {}).unwrap();
    let cfg = &r.config;
    assert_eq!(r.bc.state_counts, vec![cfg.bc_episodes, cfg.bc_episodes * (cfg.bc_horizon - 1), 0]);
    // On the states it saw, BC is the expert; its training error is 0.
    assert_eq!(&r.bc.policy[..2], &r.bc.expert[..2]);
    assert_eq!(r.bc.train_error, 0.0);
}

#[test]
fn tightrope_satisfies_the_env_contract() {
    for seed in [0, 1] {
        check_env(
            &|| mimic::envs::make("Tightrope-v0").unwrap(),
            &CheckConfig { seed, ..CheckConfig::default() },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        // With frequent gusts (and falls) too.
        check_env(
            &|| Box::new(mimic::env::TimeLimit::new(Tightrope::new(3, 0.3).unwrap(), 50)),
            &CheckConfig { seed, ..CheckConfig::default() },
        )
        .unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn tightrope_exact_cost_matches_rollouts() {
    use mimic::env::{Action, Env};
    // A policy that stays everywhere except one step left at +1; 4000 rollouts of 60 steps,
    // ε = 0.05: the exact cost must lie within 4 standard errors of the rollouts' mean.
    let rope = Tightrope::new(4, 0.05).unwrap();
    let mut policy = vec![Tightrope::STAY; rope.n_positions()];
    policy[rope.centre() + 1] = Tightrope::LEFT;
    let (t, n) = (60, 4000);
    let exact = rope.expected_cost(&policy, t).unwrap();
    let mut env = rope.clone();
    let mut obs = [0.0f32];
    let mut costs = Vec::with_capacity(n);
    for k in 0..n {
        env.reset(Some(k as u64), &mut obs).unwrap();
        let mut c = 0.0;
        for _ in 0..t {
            c -= env.step(&Action::Discrete(policy[obs[0] as usize]), &mut obs).unwrap().reward;
        }
        costs.push(c);
    }
    let (m, s) = mimic::experiments::mean_std(&costs);
    assert!((m - exact).abs() < 4.0 * s / (n as f64).sqrt(), "exact {exact}, rollouts {m} ± {s}");
}

#[test]
fn compounding_error_quick_bc_is_worse_and_grows_faster() {
    let cfg = CompoundingErrorConfig::quick();
    let r = compounding_error::run(&cfg, &mut |_, _| {}).unwrap();
    for row in &r.rows {
        // Same labels for both learners, and BC's supervised error is about ε.
        assert!(row.labels <= cfg.labels && row.labels > cfg.labels / 2, "{row:?}");
        assert!((row.bc_train_error - cfg.gust_prob).abs() < 3.0 * cfg.gust_prob, "{row:?}");
        assert!(
            row.bc_gap.0 > row.dagger_gap.0,
            "T = {}: BC {:?} DAgger {:?}",
            row.horizon,
            row.bc_gap,
            row.dagger_gap
        );
    }
    // Even at this scale the exponents separate (seed 0, 3 seeds, T = 10..100, ε = 0.005).
    assert!(r.bc_exponent() > 1.6, "BC exponent {}", r.bc_exponent());
    assert!(r.dagger_exponent() < 1.3, "DAgger exponent {}", r.dagger_exponent());
    assert_eq!(r, compounding_error::run(&cfg, &mut |_, _| {}).unwrap(), "same seed, same result");
}

#[test]
fn compounding_error_default_exponents() {
    // The default command (seed 0, 20 seeds, T = 10..1000, ε = 0.001), whose table is in
    // docs/experiments.md §2. Measured: BC 1.923, DAgger 1.000, every seed the same policies.
    // Thresholds: BC above 1.85 (a linear-growth learner has 1, and even the bend below T² at
    // εT → 1 keeps BC above 1.9), DAgger within 0.05 of 1 (quadratic growth fails).
    let r = compounding_error::run(&CompoundingErrorConfig::default(), &mut |_, _| {}).unwrap();
    for row in &r.rows {
        eprintln!("T={} BC {:?} DAgger {:?}", row.horizon, row.bc_gap, row.dagger_gap);
    }
    eprintln!("BC {:?}\nDAgger {:?}", r.bc_fit, r.dagger_fit);
    assert!(r.bc_exponent() > 1.85, "BC exponent {}", r.bc_exponent());
    assert!((r.dagger_exponent() - 1.0).abs() < 0.05, "DAgger exponent {}", r.dagger_exponent());
    // One point per horizon (the gaps are exact expectations, not samples), and the docs' claim
    // that the seeds learned the same policies (std 0) holds.
    assert_eq!(r.bc_fit.n, r.rows.len());
    assert!(r.identical_across_seeds);
    for row in &r.rows {
        assert!(row.bc_gap.1 < 1e-12 && row.dagger_gap.1 < 1e-12, "{row:?}");
        // BC's gap is close to Σ_t (1 − (1−ε)^t) ≈ εT²/2 (docs §2), DAgger's to εT.
        let t = row.horizon as f64;
        let bc_formula: f64 = (1..=row.horizon).map(|k| 1.0 - (1.0 - 0.001f64).powi(k as i32)).sum();
        assert!((row.bc_gap.0 / bc_formula - 1.0).abs() < 0.1, "T={t}: BC {} vs {bc_formula}", row.bc_gap.0);
        assert!((row.dagger_gap.0 / (0.001 * t) - 1.0).abs() < 0.05, "T={t}: DAgger {}", row.dagger_gap.0);
    }
}

#[test]
fn ftrl_average_regret_is_below_its_bound() {
    use mimic::online::experiment::{ftrl_regret, FtrlRegretConfig};
    // Quick grid (T = 10, 100, 1000; 3 seeds; seed 0): every game's regret below the theory's
    // bound, so the average regret R_T/T is below bound/T, and it falls with T.
    let r = ftrl_regret(&FtrlRegretConfig::quick()).unwrap();
    for row in &r.rows {
        let t = row.horizon as f64;
        assert!(row.max_regret <= row.bound, "{row:?}");
        assert!(row.average_regret.mean <= row.bound / t, "{row:?}");
    }
    for w in r.rows.windows(2) {
        if (w[0].learner, w[0].adversary) == (w[1].learner, w[1].adversary) {
            assert!(w[1].average_regret.mean < w[0].average_regret.mean, "{:?} then {:?}", w[0], w[1]);
        }
    }
}

#[test]
fn dagger_average_regret_vanishes_and_bc_s_does_not() {
    let cfg = DaggerRegretConfig::quick();
    let r = dagger_regret::run(&cfg, &mut |_, _| {}).unwrap();
    for run in &r.runs {
        assert_eq!(run.avg_regret.len(), cfg.dagger.rounds);
        // Follow-the-Leader on Tightrope: after the first round that sees the off-centre cells, the
        // learner plays the hindsight-optimal policy, so the cumulative regret R_n stays near R_1
        // and the average regret falls as 1/n (docs §5a: 0.057 → 0.0029 over 20 rounds, R_20 ≈
        // R_1). Threshold: R_n ≤ 1.5 R_1 + 0.002 n (an "average regret < 0.05" held after round 2
        // and a constant-regret player like BC, R_n ≈ 0.047 n, fails this one).
        let n = run.avg_regret.len() as f64;
        let last = *run.avg_regret.last().unwrap();
        let r1 = run.avg_regret[0];
        assert!(r1 > 0.0, "round 1 has regret: {:?}", run.avg_regret);
        assert!(last * n <= 1.5 * r1 + 0.002 * n, "R_n = {} vs R_1 = {r1}: {:?}", last * n, run.avg_regret);
        let bc_last = *run.bc_avg_regret.last().unwrap();
        assert!(
            bc_last * n > 1.5 * run.bc_avg_regret[0] + 0.002 * n,
            "BC's R_n must grow: {:?}",
            run.bc_avg_regret
        );
        // BC keeps playing "stay" off the centre, where the expert says "left".
        assert!(*run.bc_avg_regret.last().unwrap() > last, "{:?} vs {:?}", run.bc_avg_regret, run.avg_regret);
    }
}

#[test]
fn dagger_trainer_regret_on_cartpole_falls_below_bc_s() {
    use dagger_regret::TrainerRegretConfig;
    // The main DAgger trainer on CartPole-v1 with the heuristic expert and a linear softmax policy,
    // at quick scale: 2 seeds from seed 0, 10 rounds of ≥ 300 steps, 15 BC epochs (about 1.5 s).
    let cfg = TrainerRegretConfig::quick();
    let r = dagger_regret::run_trainer(&cfg, &mut |_, _| {}).unwrap();
    assert_eq!(r.runs.len(), cfg.seeds);
    for run in &r.runs {
        let (dg, bc) = (&run.dagger, &run.bc);
        assert_eq!((dg.len(), bc.len()), (cfg.dagger.rounds, cfg.dagger.rounds));
        for x in dg.iter().chain(bc) {
            // The best policy in hindsight is (approximately) a minimiser over Π, and the played
            // policies are in Π: its loss is at most the player's mean online loss, up to BC's
            // optimisation error (tolerance 0.02 nats; measured gaps are ≥ 0.1).
            assert!(x.hindsight_loss <= x.mean_online_loss + 0.02, "{x:?}");
            assert!((x.avg_regret - (x.mean_online_loss - x.hindsight_loss)).abs() < 1e-12);
            assert!(x.labels >= cfg.dagger.min_steps, "{x:?}");
        }
        let (d_last, b_last) = (dg.last().unwrap(), bc.last().unwrap());
        eprintln!(
            "DAgger avg regret {:?}\nBC avg regret {:?}",
            dg.iter().map(|x| x.avg_regret).collect::<Vec<_>>(),
            bc.iter().map(|x| x.avg_regret).collect::<Vec<_>>()
        );
        // DAgger's average regret falls from its peak towards 0 (no regret), and ends far below
        // BC's, which stays bounded away from 0 because BC never trains on its own states.
        // Round 1's regret is small (D_1 is the expert's own data), so the fall is measured from
        // the peak. Thresholds restated after the seed scheme (training episodes from
        // mimic::seeds) changed the rollouts: seed 0 measured DAgger 0.108 peak → 0.067 at round
        // 10, BC 0.98 → 0.48; seed 1 DAgger 1.06 → 0.39, BC ≈ 1.0; the earlier "below half of round 1" and "BC stays at 1.0" held
        // only for the old episodes. Restated again for SB3's orthogonal policy init (BcConfig::init,
        // issue 12): seed 0 measured DAgger 0.277 → 0.099 and BC 0.012 → 0.290 (seed 1: DAgger
        // 1.09 peak → 0.40, BC 0.97–1.06), so BC's
        // floor is 0.2 (it was 0.3), still bounded away from DAgger's end.
        let peak = dg.iter().map(|x| x.avg_regret).fold(0.0, f64::max);
        let peak_dis = dg.iter().map(|x| x.avg_regret_disagreement).fold(0.0, f64::max);
        assert!(d_last.avg_regret < 0.75 * peak, "{dg:?}");
        assert!(d_last.avg_regret_disagreement < 0.5 * peak_dis, "{dg:?}");
        assert!(b_last.avg_regret > 0.2, "{bc:?}");
        assert!(d_last.avg_regret < 0.5 * b_last.avg_regret, "DAgger {d_last:?} BC {b_last:?}");
        assert!(
            d_last.avg_regret_disagreement < b_last.avg_regret_disagreement,
            "DAgger {d_last:?} BC {b_last:?}"
        );
    }
    // Same seed, same numbers, bit for bit.
    assert_eq!(r, dagger_regret::run_trainer(&cfg, &mut |_, _| {}).unwrap());
    // Another first seed, other numbers.
    let other = TrainerRegretConfig { seed: 7, seeds: 1, ..cfg.clone() };
    assert_ne!(r.runs[0], dagger_regret::run_trainer(&other, &mut |_, _| {}).unwrap().runs[0]);
}
