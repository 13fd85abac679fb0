//! `mimic experiment dagger-regret`: DAgger as Follow-the-Regularized-Leader: its regret per round.

use std::fmt::Write as _;

use anyhow::{bail, Result};
use mimic::experiments::dagger_regret::{self, DaggerRegretConfig};
use serde_json::json;

use super::*;
use crate::output::{Csv, RunDir};
use crate::plot::{write_plot, Chart, Series};

pub(super) fn dagger_regret_cmd(args: &Args, dir: &RunDir) -> Result<()> {
    let base = DaggerRegretConfig::default();
    let env = args.env.clone().unwrap_or(base.env.clone());
    if args.expert.is_some() || !dagger_regret::tabular_fits(&env)? {
        return dagger_regret_trainer_cmd(args, dir, env);
    }
    let mut cfg = DaggerRegretConfig { env, seeds: args.seeds.unwrap_or(base.seeds), ..base };
    cfg.dagger.seed = args.seed;
    if let Some(n) = args.rounds {
        cfg.dagger.rounds = n;
    }
    let pb = progress_bar(cfg.seeds, "dagger-regret");
    let r = dagger_regret::run(&cfg, &mut |d, _| pb.set_position(d as u64))?;
    pb.finish_and_clear();
    let n = cfg.dagger.rounds;
    let col = |f: &dyn Fn(&dagger_regret::DaggerRun) -> &Vec<f64>, i: usize| -> (f64, f64) {
        ms(&r.runs.iter().map(|run| f(run)[i]).collect::<Vec<_>>())
    };
    let mut md = String::new();
    writeln!(md, "# DAgger as online learning: average regret per round on {}\n", cfg.env)?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "Tabular ERM learner; round 0 = {e} expert episodes, then {n} rounds of {e} episodes of \
         π̂_i (ERM on all earlier rounds), labelled by the expert. Online loss ℓ_i(π̂_i) = 0-1 loss \
         of π̂_i on round i's new data; average regret after n rounds = (1/n)Σ ℓ_i(π̂_i) − \
         min_π (1/n)Σ ℓ_i(π) (the best tabular policy in hindsight). BC plays its policy (ERM on \
         round 0) in every round. Mean ± std over {} seeds. Episodes (`mimic::seeds`, {}): \
         training episodes of the run seed only, each used once: DAgger's rounds 0–{n} on episodes \
         0 … {}, BC's rounds 1–{n} on the next {}.\n",
        cfg.seeds,
        run_seeds(cfg.dagger.seed, cfg.seeds),
        (n + 1) * cfg.dagger.episodes_per_round - 1,
        n * cfg.dagger.episodes_per_round,
        e = cfg.dagger.episodes_per_round
    )?;
    writeln!(md, "| round | DAgger ℓ_i(π̂_i) | DAgger avg regret | DAgger return | BC ℓ_i(π_BC) | BC avg regret | BC return |")?;
    writeln!(md, "|---|---|---|---|---|---|---|")?;
    let mut csv = Csv::new(&[
        "round",
        "dagger_online_loss_mean",
        "dagger_online_loss_std",
        "dagger_avg_regret_mean",
        "dagger_avg_regret_std",
        "dagger_return_mean",
        "bc_online_loss_mean",
        "bc_avg_regret_mean",
        "bc_avg_regret_std",
        "bc_return_mean",
        "seeds",
    ]);
    let (mut dg, mut dg_band, mut bcp, mut bc_band, mut dl, mut bl) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for i in 0..n {
        let l = col(&|x| &x.online_loss, i);
        let rg = col(&|x| &x.avg_regret, i);
        let ret = col(&|x| &x.round_return, i);
        let bl_i = col(&|x| &x.bc_online_loss, i);
        let brg = col(&|x| &x.bc_avg_regret, i);
        let bret = col(&|x| &x.bc_round_return, i);
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} |",
            i + 1,
            pm(l, 4),
            pm(rg, 4),
            pm(ret, 2),
            pm(bl_i, 4),
            pm(brg, 4),
            pm(bret, 2)
        )?;
        csv.row(&[
            (i + 1).to_string(),
            l.0.to_string(),
            l.1.to_string(),
            rg.0.to_string(),
            rg.1.to_string(),
            ret.0.to_string(),
            bl_i.0.to_string(),
            brg.0.to_string(),
            brg.1.to_string(),
            bret.0.to_string(),
            cfg.seeds.to_string(),
        ]);
        let x = (i + 1) as f64;
        dg.push((x, rg.0));
        dg_band.push(rg.1);
        bcp.push((x, brg.0));
        bc_band.push(brg.1);
        dl.push((x, l.0));
        bl.push((x, bl_i.0));
    }
    let expert_ret = ms(&r.runs.iter().map(|x| x.expert_return).collect::<Vec<_>>());
    let bc_train = ms(&r.runs.iter().map(|x| x.bc_train_error).collect::<Vec<_>>());
    let hind = ms(&r.runs.iter().map(|x| x.hindsight_loss).collect::<Vec<_>>());
    writeln!(
        md,
        "\nExpert return {}; BC's training error (on the expert's states) {}; DAgger's best policy in \
         hindsight has average loss {} over the {n} rounds.\n",
        pm(expert_ret, 2),
        pm(bc_train, 4),
        pm(hind, 4)
    )?;
    writeln!(md, "![average regret](avg_regret.png)\n\n![online loss](online_loss.png)")?;
    regret_plot(
        &dir.path("avg_regret"),
        &Chart::linear(
            &format!("Average regret per round on {}", cfg.env),
            "round n",
            "average regret R_n / n (0-1 loss)",
        ),
        (dg, dg_band),
        (bcp, bc_band),
    )?;
    write_plot(
        &dir.path("online_loss"),
        &Chart::linear(
            &format!("Online loss on each round's new data, {}", cfg.env),
            "round i",
            "ℓ_i(π̂_i): 0-1 loss on the states π̂_i visits",
        ),
        &[Series::line("DAgger π̂_i", dl), Series::line("BC π_BC", bl)],
    )?;
    let last = |f: &dyn Fn(&dagger_regret::DaggerRun) -> &Vec<f64>| col(f, n - 1).0;
    let summary = json!({
        "experiment": "dagger-regret",
        "learner": "tabular",
        "env": cfg.env,
        "rounds": n,
        "seeds": cfg.seeds,
        "dagger_avg_regret_final": last(&|x| &x.avg_regret),
        "bc_avg_regret_final": last(&|x| &x.bc_avg_regret),
        "dagger_avg_regret": r.runs.iter().map(|x| x.avg_regret.clone()).collect::<Vec<_>>(),
        "out": dir.root(),
    });
    finish(args, dir, md, csv, summary)
}

/// dagger-regret through the main DAgger trainer (learned policy, an expert of `mimic::experts`).
pub(super) fn dagger_regret_trainer_cmd(args: &Args, dir: &RunDir, env: String) -> Result<()> {
    use mimic::algos::dagger::RegretRound;
    use mimic::experiments::dagger_regret::{TrainerRegretConfig, TrainerRegretRun};
    let base = TrainerRegretConfig::default();
    let mut cfg =
        TrainerRegretConfig { env, seeds: args.seeds.unwrap_or(base.seeds), seed: args.seed, ..base };
    if let Some(e) = &args.expert {
        cfg.expert = e.parse()?;
    }
    if let Some(n) = args.rounds {
        cfg.dagger.rounds = n;
    }
    let pb = progress_bar(cfg.seeds * (cfg.dagger.rounds + 1), "dagger-regret");
    let r = dagger_regret::run_trainer(&cfg, &mut |d, _| pb.set_position(d as u64))?;
    pb.finish_and_clear();
    // Rounds every seed completed (a label budget could end a run early).
    let n = r.runs.iter().map(|x| x.dagger.len()).min().unwrap_or(0);
    if n == 0 {
        bail!("no DAgger round collected data");
    }
    type Get = dyn Fn(&RegretRound) -> f64;
    let col = |who: &dyn Fn(&TrainerRegretRun) -> &Vec<RegretRound>, f: &Get, i: usize| {
        ms(&r.runs.iter().map(|run| f(&who(run)[i])).collect::<Vec<_>>())
    };
    fn dgr(x: &TrainerRegretRun) -> &Vec<RegretRound> {
        &x.dagger
    }
    fn bcr(x: &TrainerRegretRun) -> &Vec<RegretRound> {
        &x.bc
    }
    let dc = &cfg.dagger;
    let class = match &dc.bc.policy {
        mimic::policy::PolicyClass::Linear => "linear".to_string(),
        other => format!("{other:?}"),
    };
    let loss = match r.loss {
        mimic::policy::Loss::CrossEntropy => "cross-entropy, nats",
        mimic::policy::Loss::Mse => "squared error",
        mimic::policy::Loss::GaussianNll => "Gaussian NLL, nats",
        mimic::policy::Loss::GaussianMixture { .. } => "Gaussian-mixture NLL, nats",
        mimic::policy::Loss::Huber => "Huber",
    };
    let mut md = String::new();
    writeln!(md, "# DAgger as online learning: average regret per round on {}\n", cfg.env)?;
    writeln!(md, "Command: `{}`\n", command_line())?;
    writeln!(
        md,
        "The main DAgger trainer (`mimic::algos::dagger::DaggerTrainer`), expert `{}`, {class} policy \
         trained by BC ({} epochs, batch {}, lr {}, warm start). D_0 = {} expert episode(s); \
         π̂_1 = π_BC = BC(D_0); then {} rounds, each rolling out π̂_i alone (β = 0) for at least {} \
         episode(s) and {} steps, labelled by the expert, and retraining on all data. Online loss \
         ℓ_i(π̂_i): the surrogate BC minimises ({loss}) and the 0-1 disagreement of \
         π̂_i on round i's new data, before training on it. Best policy in hindsight after n rounds: \
         the same class and BC config trained on D_1 ∪ … ∪ D_n with round i's pairs weighted 1/|D_i| \
         (approximate: a non-convex or finitely trained fit, so the regret can be slightly off, \
         even negative). Average regret R_n/n = (1/n)Σ ℓ_i(π̂_i) − (1/n)Σ ℓ_i(π^hind_n). BC plays \
         π_BC in every round on its own rollouts (same sizes). Mean ± std over {} seeds. Episodes \
         (`mimic::seeds`, {}): training episodes of the run seed only, each used once: D_0 on \
         episodes 0 … {}, DAgger's rollouts after them, BC's after DAgger's last (the returns \
         are those rollouts').\n",
        cfg.expert,
        dc.bc.epochs,
        dc.bc.batch_size,
        dc.bc.lr,
        cfg.demo_episodes,
        dc.rounds,
        dc.min_episodes,
        dc.min_steps,
        cfg.seeds,
        run_seeds(cfg.seed, cfg.seeds),
        cfg.demo_episodes - 1
    )?;
    writeln!(
        md,
        "| round | DAgger ℓ_i(π̂_i) | DAgger hindsight | DAgger avg regret | DAgger 0-1 avg regret | DAgger return | BC ℓ_i(π_BC) | BC avg regret | BC 0-1 avg regret | BC return |"
    )?;
    writeln!(md, "|---|---|---|---|---|---|---|---|---|---|")?;
    let mut csv = Csv::new(&[
        "round",
        "dagger_online_loss_mean",
        "dagger_online_loss_std",
        "dagger_online_disagreement_mean",
        "dagger_hindsight_loss_mean",
        "dagger_hindsight_loss_std",
        "dagger_hindsight_disagreement_mean",
        "dagger_avg_regret_mean",
        "dagger_avg_regret_std",
        "dagger_avg_regret_01_mean",
        "dagger_avg_regret_01_std",
        "dagger_return_mean",
        "bc_online_loss_mean",
        "bc_online_disagreement_mean",
        "bc_hindsight_loss_mean",
        "bc_avg_regret_mean",
        "bc_avg_regret_std",
        "bc_avg_regret_01_mean",
        "bc_avg_regret_01_std",
        "bc_return_mean",
        "seeds",
    ]);
    let (mut dg, mut dg_band, mut bcp, mut bc_band) = (vec![], vec![], vec![], vec![]);
    let (mut dg01, mut dg01_band, mut bc01, mut bc01_band) = (vec![], vec![], vec![], vec![]);
    let (mut dl, mut bl, mut hl) = (vec![], vec![], vec![]);
    let ret = |f: &dyn Fn(&TrainerRegretRun) -> &Vec<f64>, i: usize| {
        ms(&r.runs.iter().map(|x| f(x)[i]).collect::<Vec<_>>())
    };
    for i in 0..n {
        let l = col(&dgr, &|x| x.online_loss, i);
        let ld = col(&dgr, &|x| x.online_disagreement, i);
        let h = col(&dgr, &|x| x.hindsight_loss, i);
        let hd = col(&dgr, &|x| x.hindsight_disagreement, i);
        let rg = col(&dgr, &|x| x.avg_regret, i);
        let rg01 = col(&dgr, &|x| x.avg_regret_disagreement, i);
        let bl_i = col(&bcr, &|x| x.online_loss, i);
        let bld = col(&bcr, &|x| x.online_disagreement, i);
        let bh = col(&bcr, &|x| x.hindsight_loss, i);
        let brg = col(&bcr, &|x| x.avg_regret, i);
        let brg01 = col(&bcr, &|x| x.avg_regret_disagreement, i);
        let dret = ret(&|x| &x.dagger_return, i);
        let bret = ret(&|x| &x.bc_return, i);
        writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            i + 1,
            pm(l, 4),
            pm(h, 4),
            pm(rg, 4),
            pm(rg01, 4),
            pm(dret, 1),
            pm(bl_i, 4),
            pm(brg, 4),
            pm(brg01, 4),
            pm(bret, 1)
        )?;
        csv.row(&[
            (i + 1).to_string(),
            l.0.to_string(),
            l.1.to_string(),
            ld.0.to_string(),
            h.0.to_string(),
            h.1.to_string(),
            hd.0.to_string(),
            rg.0.to_string(),
            rg.1.to_string(),
            rg01.0.to_string(),
            rg01.1.to_string(),
            dret.0.to_string(),
            bl_i.0.to_string(),
            bld.0.to_string(),
            bh.0.to_string(),
            brg.0.to_string(),
            brg.1.to_string(),
            brg01.0.to_string(),
            brg01.1.to_string(),
            bret.0.to_string(),
            cfg.seeds.to_string(),
        ]);
        let x = (i + 1) as f64;
        dg.push((x, rg.0));
        dg_band.push(rg.1);
        bcp.push((x, brg.0));
        bc_band.push(brg.1);
        dg01.push((x, rg01.0));
        dg01_band.push(rg01.1);
        bc01.push((x, brg01.0));
        bc01_band.push(brg01.1);
        dl.push((x, l.0));
        bl.push((x, bl_i.0));
        hl.push((x, h.0));
    }
    let expert_ret = ms(&r.runs.iter().map(|x| x.expert_return).collect::<Vec<_>>());
    let bc_train = ms(&r.runs.iter().map(|x| x.bc_train_loss).collect::<Vec<_>>());
    let bc_train01 = ms(&r.runs.iter().map(|x| x.bc_train_disagreement).collect::<Vec<_>>());
    let labels = ms(&r.runs.iter().map(|x| x.labels as f64).collect::<Vec<_>>());
    let last = |who: &dyn Fn(&TrainerRegretRun) -> &Vec<RegretRound>, f: &Get| col(who, f, n - 1);
    let (d_last, b_last) = (last(&dgr, &|x| x.avg_regret), last(&bcr, &|x| x.avg_regret));
    let (d_first, b_first) = (col(&dgr, &|x| x.avg_regret, 0), col(&bcr, &|x| x.avg_regret, 0));
    writeln!(
        md,
        "\nExpert return {}; π_BC's loss on D_0 (its training data) {}, disagreement {}; DAgger used \
         {} labels. Average regret from round 1 to {n}: **DAgger {:.4} → {:.4}**, **BC {:.4} → {:.4}** \
         ({loss}).\n",
        pm(expert_ret, 1),
        pm(bc_train, 4),
        pm(bc_train01, 4),
        pm(labels, 0),
        d_first.0,
        d_last.0,
        b_first.0,
        b_last.0
    )?;
    writeln!(
        md,
        "![average regret](avg_regret.png)\n\n![average 0-1 regret](avg_regret_01.png)\n\n![online loss](online_loss.png)"
    )?;
    regret_plot(
        &dir.path("avg_regret"),
        &Chart::linear(
            &format!("Average regret per round on {} (main DAgger trainer)", cfg.env),
            "round n",
            &format!("average regret R_n / n ({loss})"),
        ),
        (dg, dg_band),
        (bcp, bc_band),
    )?;
    regret_plot(
        &dir.path("avg_regret_01"),
        &Chart::linear(
            &format!("Average 0-1 regret per round on {} (main DAgger trainer)", cfg.env),
            "round n",
            "average regret R_n / n (0-1 disagreement)",
        ),
        (dg01, dg01_band),
        (bc01, bc01_band),
    )?;
    write_plot(
        &dir.path("online_loss"),
        &Chart::linear(
            &format!("Online loss on each round's new data, {}", cfg.env),
            "round i",
            &format!("ℓ_i: loss on round i's new data ({loss})"),
        ),
        &[
            Series::line("DAgger ℓ_i(π̂_i)", dl),
            Series::line("BC ℓ_i(π_BC)", bl),
            Series { dashed: true, ..Series::line("DAgger best in hindsight (1/n)Σ ℓ_i(π^hind_n)", hl) },
        ],
    )?;
    let summary = json!({
        "experiment": "dagger-regret",
        "learner": "dagger-trainer",
        "env": cfg.env,
        "expert": cfg.expert.to_string(),
        "rounds": n,
        "seeds": cfg.seeds,
        "dagger_avg_regret_final": d_last.0,
        "bc_avg_regret_final": b_last.0,
        "dagger_avg_regret_01_final": last(&dgr, &|x| x.avg_regret_disagreement).0,
        "bc_avg_regret_01_final": last(&bcr, &|x| x.avg_regret_disagreement).0,
        "dagger_hindsight_loss_final": last(&dgr, &|x| x.hindsight_loss).0,
        "dagger_mean_online_loss_final": last(&dgr, &|x| x.mean_online_loss).0,
        "dagger_avg_regret": r.runs.iter().map(|x| x.dagger.iter().map(|y| y.avg_regret).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "bc_avg_regret": r.runs.iter().map(|x| x.bc.iter().map(|y| y.avg_regret).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "out": dir.root(),
    });
    finish(args, dir, md, csv, summary)
}

/// The average-regret plot of both dagger-regret variants: DAgger against BC never updated, each
/// a mean line with its ±std band over seeds.
fn regret_plot(
    stem: &std::path::Path,
    chart: &Chart,
    dagger: (Vec<(f64, f64)>, Vec<f64>),
    bc: (Vec<(f64, f64)>, Vec<f64>),
) -> Result<()> {
    write_plot(
        stem,
        chart,
        &[
            Series::with_band("DAgger (mean ± std)", dagger.0, dagger.1),
            Series::with_band("BC, never updated (mean ± std)", bc.0, bc.1),
        ],
    )
}
