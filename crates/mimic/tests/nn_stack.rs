//! The shared neural-network stack (issue 11): one MLP for every learner, PyTorch's
//! initialisation, one one-hot rule, gradients checked against burn's autodiff and finite
//! differences, and run folders written before the change still loading.

use std::path::{Path, PathBuf};

use mimic::nn::{
    one_hot, Activation, LinearModel, Loss, Mlp, MlpSpec, Model, NnError, ObsEncoder, Targets,
};
use mimic::policy::{Labels, LearnedPolicy, PolicyClass, PolicyInit};
use mimic::env::{Action, Env, Space};
use mimic::experts::PolicyExpert;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/old_runs")
}

/// The one one-hot rule: an index that is not an integer in `0..n` is an error on every batch
/// path (network encoder, policy batches), never a silently clamped or zeroed feature.
#[test]
fn one_hot_out_of_range_is_an_error_everywhere() {
    let mut v = [0.0f32; 4];
    for bad in [4.0, -1.0, 1.5, f32::NAN, 1e9] {
        let e = one_hot(bad, 4, &mut v).unwrap_err();
        assert!(matches!(e, NnError::OneHot { n: 4, .. }), "{bad}: {e}");
        assert!(e.to_string().contains("0..4"), "{e}");
    }
    one_hot(3.0, 4, &mut v).unwrap();
    assert_eq!(v, [0.0, 0.0, 0.0, 1.0]);
    let enc = ObsEncoder::OneHot { n: 4 };
    let mut out = Vec::new();
    assert!(enc.encode_batch(&[0.0, 3.0], 2, &mut out).is_ok());
    assert!(matches!(enc.encode_batch(&[0.0, 4.0], 2, &mut out), Err(NnError::OneHot { .. })));
    let p = LearnedPolicy::new(
        PolicyClass::Linear,
        Loss::CrossEntropy,
        &Space::discrete(4),
        &Space::discrete(2),
        &mut mimic::rng::split(0, "test"),
    )
    .unwrap();
    let e = p.check_batch(&[1.0, 4.0], &Labels::Discrete(vec![0, 1])).unwrap_err().to_string();
    assert!(e.contains("observation 1") && e.contains("0..4"), "{e}");
}

/// PyTorch's `nn.Linear.reset_parameters`: weight and bias ~ U(−1/√fan_in, 1/√fan_in), for DQN's
/// networks and for a policy asked for `PolicyInit::Torch` (one implementation, `MlpLayout::init`).
#[test]
fn initialisation_is_pytorchs_for_q_networks_and_torch_policies() {
    let spec = MlpSpec { input: 16, hidden: vec![64], output: 4, activation: Activation::Relu };
    let m = Mlp::new(spec, &mut mimic::rng::split(0, "init")).unwrap();
    let p = LearnedPolicy::new_with_init(
        PolicyClass::Mlp { hidden: vec![64] },
        Loss::CrossEntropy,
        &Space::flat_box(vec![-1.0; 16], vec![1.0; 16]),
        &Space::discrete(4),
        PolicyInit::Torch,
        &mut mimic::rng::split(0, "init"),
    )
    .unwrap();
    for params in [m.params(), p.params()] {
        for (range, fan_in) in [(0..16 * 64 + 64, 16.0f32), (16 * 64 + 64..params.len(), 64.0)] {
            let bound = 1.0 / fan_in.sqrt();
            let xs = &params[range];
            assert!(xs.iter().all(|x| x.abs() <= bound), "bound {bound}");
            // U(−b, b) has variance b²/3; over ≥ 260 draws the sample variance is within 25%.
            let var = xs.iter().map(|x| (x * x) as f64).sum::<f64>() / xs.len() as f64;
            let want = (bound * bound / 3.0) as f64;
            assert!((var / want - 1.0).abs() < 0.25, "variance {var} vs {want}");
        }
    }
}

/// A policy's default initialisation is SB3's actor (`ortho_init=True`): every weight, as
/// PyTorch's `[d_out, d_in]`, is gain × a matrix with orthonormal rows (d_out ≤ d_in) or columns
/// (d_out > d_in), gain √2 on the hidden layers and 0.01 on the output layer; biases 0.
#[test]
fn a_policys_default_initialisation_is_sb3s_orthogonal_actor_init() {
    let make = || {
        LearnedPolicy::new(
            PolicyClass::Mlp { hidden: vec![64, 32] },
            Loss::Mse,
            &Space::flat_box(vec![-1.0; 16], vec![1.0; 16]),
            &Space::flat_box(vec![-1.0; 2], vec![1.0; 2]),
            &mut mimic::rng::split(0, "init"),
        )
        .unwrap()
    };
    let p = make();
    let layout = p.layout();
    let sizes = [16usize, 64, 32, 2];
    for l in 0..3 {
        let (w, b) = layout.layer_offsets(l).unwrap();
        let (ni, no) = (sizes[l], sizes[l + 1]);
        let gain = if l == 2 { 0.01f64 } else { std::f64::consts::SQRT_2 };
        let at = |i: usize, o: usize| p.params()[w + i * no + o] as f64; // stored [d_in, d_out]
                                                                         // The Gram matrix of the shorter side's vectors is gain² I.
        let (count, len) = (ni.min(no), ni.max(no));
        for a in 0..count {
            for c in 0..count {
                let dot: f64 =
                    (0..len).map(|k| if no > ni { at(a, k) * at(c, k) } else { at(k, a) * at(k, c) }).sum();
                let want = if a == c { gain * gain } else { 0.0 };
                assert!((dot - want).abs() < 1e-5 * (1.0 + gain * gain), "layer {l} ({a},{c}): {dot}");
            }
        }
        assert!(p.params()[b..b + no].iter().all(|&x| x == 0.0), "layer {l} biases");
    }
    // The Gaussian-free MSE head has no own parameters; the same seed gives the same policy.
    assert_eq!(p.params(), make().params());
}

/// BC's policy network *is* the MLP of the Q-networks: with the same parameters a policy's raw
/// outputs and an `Mlp`'s outputs are the same numbers.
#[test]
fn a_policy_network_is_the_shared_mlp() {
    let obs = Space::flat_box(vec![-1.0; 3], vec![1.0; 3]);
    let mut p = LearnedPolicy::new(
        PolicyClass::Mlp { hidden: vec![5, 4] },
        Loss::CrossEntropy,
        &obs,
        &Space::discrete(2),
        &mut mimic::rng::split(4, "test"),
    )
    .unwrap();
    let mut m = Mlp::zeros(p.layout().spec().clone()).unwrap();
    assert_eq!(m.mlp_spec().activation, Activation::Tanh);
    m.params_mut().copy_from_slice(p.params());
    let x = [0.3, -0.7, 0.9];
    let (mut a, mut b) = ([0.0f32; 2], [0.0f32; 2]);
    p.output(&x, &mut a); // features: mean 0, std 1 until fitted
    m.predict_one(&x, &mut b);
    assert_eq!(a, b);
}

/// Every layer kind's gradient: the fused host pass of the MLP against burn's autodiff (the GPU
/// path) and against central finite differences, for each activation; the linear model against
/// finite differences; and every loss.
#[test]
fn gradient_check_of_every_layer_and_loss() {
    let n = 5;
    let x: Vec<f32> = (0..n * 3).map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.25).collect();
    let y: Vec<f32> = (0..n * 2).map(|i| ((i * 3 % 5) as f32 - 2.0) * 0.5).collect();
    let classes = [0usize, 1, 1, 0, 1];
    for act in [Activation::Relu, Activation::Tanh, Activation::Identity] {
        let spec = MlpSpec { input: 3, hidden: vec![6, 4], output: 2, activation: act };
        let m = Mlp::new(spec, &mut mimic::rng::split(9, "init")).unwrap();
        for (loss, t) in [
            (Loss::Mse, Targets::Values(&y)),
            (Loss::Huber, Targets::Values(&y)),
            (Loss::CrossEntropy, Targets::Classes(&classes)),
        ] {
            let mut g = vec![0.0; m.params().len()];
            let l = m.loss_grad(&x, n, &t, loss, &mut g).unwrap().loss;
            // burn's autodiff is the exact reference where the build has it (feature `gpu`);
            // the finite differences below run in every build.
            #[cfg(feature = "gpu")]
            {
                let mut gb = vec![0.0; g.len()];
                let mut head = |o: &[f32], d: &mut [f32]| loss.eval(o, n, 2, &t, d).0;
                let lb = m
                    .grad_with_burn(mimic::nn::ComputeDevice::Flex, &x, n, &mut head, &mut gb)
                    .unwrap();
                assert!((l - lb).abs() < 1e-5, "{act:?} {loss}: {l} vs burn {lb}");
                for j in 0..g.len() {
                    assert!(
                        (g[j] - gb[j]).abs() < 1e-5 + 1e-4 * gb[j].abs(),
                        "{act:?} {loss} θ{j}: {} vs burn {}",
                        g[j],
                        gb[j]
                    );
                }
            }
            let _ = l;
            if act != Activation::Relu {
                // (ReLU's kinks make finite differences one-sided; burn's exact gradient covers it.)
                let mut scratch = vec![0.0; g.len()];
                for j in 0..g.len() {
                    let (mut a, mut b) = (m.clone(), m.clone());
                    a.params_mut()[j] += 1e-2;
                    b.params_mut()[j] -= 1e-2;
                    let fd = (a.loss_grad(&x, n, &t, loss, &mut scratch).unwrap().loss
                        - b.loss_grad(&x, n, &t, loss, &mut scratch).unwrap().loss)
                        / 2e-2;
                    assert!(
                        (fd - g[j]).abs() < 2e-3 + 1e-2 * fd.abs(),
                        "{act:?} {loss} θ{j}: fd {fd} vs {}",
                        g[j]
                    );
                }
            }
        }
    }
    let mut lm = LinearModel::new(3, 2, &mut mimic::rng::split(1, "init")).unwrap();
    let t = Targets::Values(&y);
    let mut g = vec![0.0; lm.params().len()];
    lm.loss_grad(&x, n, &t, Loss::Mse, &mut g).unwrap();
    let mut scratch = g.clone();
    for j in 0..g.len() {
        let v = lm.params()[j];
        lm.params_mut()[j] = v + 1e-2;
        let la = lm.loss_grad(&x, n, &t, Loss::Mse, &mut scratch).unwrap().loss;
        lm.params_mut()[j] = v - 1e-2;
        let lb = lm.loss_grad(&x, n, &t, Loss::Mse, &mut scratch).unwrap().loss;
        lm.params_mut()[j] = v;
        assert!(((la - lb) / 2e-2 - g[j]).abs() < 2e-3, "linear θ{j}");
    }
}

/// Observations and actions of a rollout written by the old binary.
fn rollout(dir: &Path) -> Vec<(Vec<f32>, Action)> {
    let d = mimic::data::read_dataset(dir.join("rollout.parquet")).unwrap();
    let mut v = Vec::new();
    for t in d.trajectories() {
        for k in 0..t.len() {
            v.push((t.obs(k).to_vec(), t.actions().get(k).unwrap()));
        }
    }
    assert!(v.len() > 20, "{} steps", v.len());
    v
}

/// Run folders written by mimic before the shared stack (crates/mimic/tests/fixtures/old_runs,
/// made with the binary of commit 9dd7949: a BC MLP policy on CartPole, a Gaussian-NLL policy on
/// Pendulum, a DQN network on CartPole) still load, and act as they did then: every action of a
/// rollout recorded with the old binary is reproduced.
#[test]
fn run_folders_from_before_the_shared_stack_still_load_and_act_the_same() {
    for (run, env) in
        [("bc_cartpole", "CartPole-v1"), ("bc_pendulum", "Pendulum-v1"), ("dqn_cartpole", "CartPole-v1")]
    {
        let dir = fixtures().join(run);
        let spec = mimic::envs::make(env).unwrap().spec().clone();
        let mut expert = PolicyExpert::load(&dir, &spec).unwrap_or_else(|e| panic!("{run}: {e}"));
        let steps = rollout(&dir);
        let mut worst = 0.0f32;
        for (k, (obs, a)) in steps.iter().enumerate() {
            let b = expert.act(obs).unwrap();
            match (a, &b) {
                (Action::Discrete(x), Action::Discrete(y)) => assert_eq!(x, y, "{run} step {k}"),
                (Action::Continuous(x), Action::Continuous(y)) => {
                    for (p, q) in x.iter().zip(y.iter()) {
                        worst = worst.max((p - q).abs());
                    }
                }
                _ => panic!("{run} step {k}: {a:?} vs {b:?}"),
            }
        }
        // The old and new host loops sum in different orders: continuous means agree to rounding.
        assert!(worst < 1e-4, "{run}: largest action difference {worst}");
        if run.starts_with("bc") {
            let js =
                LearnedPolicy::from_json(&std::fs::read_to_string(dir.join("policy.json")).unwrap()).unwrap();
            let st = LearnedPolicy::from_safetensors(&std::fs::read(dir.join("policy.safetensors")).unwrap())
                .unwrap();
            assert_eq!(js.params(), st.params(), "{run}: policy.json and policy.safetensors agree");
        }
    }
}

/// The GRU's forward pass and gradient equal PyTorch's `nn.GRU` + `nn.Linear` (float64 in
/// PyTorch, float32 here) on parameters set by a formula. Golden numbers:
/// `tests/fixtures/torch/gru_torch.py` (its docstring gives the formula and the command).
#[test]
fn gru_matches_pytorch() {
    use mimic::nn::{Gru, GruWork};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/torch/gru.json");
    let g: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let sizes: Vec<usize> =
        g["sizes"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
    let (d, h, o, t) = (sizes[0], sizes[1], sizes[2], sizes[3]);
    let floats =
        |k: &str| -> Vec<f64> { g[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect() };
    let net = Gru::new(d, h, o).unwrap();
    let params: Vec<f32> =
        (0..net.n_params()).map(|i| (0.6 * (0.37 * i as f64 + 0.1).sin()) as f32).collect();
    let xs: Vec<f32> =
        (0..t).flat_map(|s| (0..d).map(move |j| (0.5 * s as f64 + 1.3 * j as f64).cos() as f32)).collect();
    let ys: Vec<f32> =
        (0..t).flat_map(|s| (0..o).map(move |k| (0.3 * (s as f64 - k as f64).sin()) as f32)).collect();
    let mut out = vec![0.0f32; t * o];
    let mut work = GruWork::default();
    net.forward_sequence(&params, &xs, &mut out, &mut work).unwrap();
    for (i, (&a, b)) in out.iter().zip(floats("out")).enumerate() {
        assert!((a as f64 - b).abs() < 1e-5, "output {i}: mimic {a}, PyTorch {b}");
    }
    let dout: Vec<f32> = out.iter().zip(&ys).map(|(a, y)| a - y).collect();
    let mut grad = vec![0.0f32; net.n_params()];
    net.backward_sequence(&params, &xs, &dout, &mut work, &mut grad).unwrap();
    let want = floats("grad");
    assert_eq!(want.len(), grad.len(), "parameter count against PyTorch's");
    for (i, (&a, b)) in grad.iter().zip(want).enumerate() {
        assert!((a as f64 - b).abs() < 1e-4 * (1.0 + b.abs()), "gradient {i}: mimic {a}, PyTorch {b}");
    }
}

/// The optimizers' steps equal PyTorch's own `torch.optim.{SGD, Adam, AdamW, RMSprop}` (float32
/// on both sides) for each configuration of the stack's `every_kind` list, over 12 steps.
/// Golden numbers: `tests/fixtures/torch/optim_torch.py` (its docstring gives the formulas).
#[test]
fn optimizers_match_pytorch() {
    use mimic::nn::{Optimizer, OptimizerConfig};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/torch/optim.json");
    let f: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let (n, steps, lr) =
        (f["n"].as_u64().unwrap() as usize, f["steps"].as_u64().unwrap() as usize, f["lr"].as_f64().unwrap());
    let cases = [
        ("sgd", OptimizerConfig::Sgd {}),
        ("adam", OptimizerConfig::adam()),
        (
            "adam_b0.8_0.99_eps1e-6_wd1e-2",
            OptimizerConfig::Adam { beta1: 0.8, beta2: 0.99, eps: 1e-6, weight_decay: 1e-2 },
        ),
        ("adamw", OptimizerConfig::adamw()),
        ("rmsprop", OptimizerConfig::rmsprop()),
        (
            "rmsprop_a0.95_eps0.01_m0.9_centered_wd1e-3",
            OptimizerConfig::RmsProp { alpha: 0.95, eps: 0.01, momentum: 0.9, centered: true, weight_decay: 1e-3 },
        ),
    ];
    for (name, cfg) in cases {
        let trace = f["cases"][name].as_array().unwrap_or_else(|| panic!("{name} in optim.json"));
        assert_eq!(trace.len(), steps);
        let mut opt = Optimizer::new(cfg, n).unwrap();
        let mut p: Vec<f32> = (0..n).map(|i| (0.5 * (0.7 * i as f64 + 0.3).sin()) as f32).collect();
        for (t, want) in trace.iter().enumerate() {
            let g: Vec<f32> =
                (0..n).map(|i| ((0.9 * i as f64 + 1.7 * t as f64).cos() * (1.0 + 0.1 * t as f64)) as f32).collect();
            opt.step(lr as f32, &mut p, &g);
            // Threshold fixed before the first comparison: parameters are of order 1 and f32's
            // epsilon is 1.2e-7; 12 steps of a few roundings each stay well inside 2e-6.
            for (i, (&a, b)) in p.iter().zip(want.as_array().unwrap()).enumerate() {
                let b = b.as_f64().unwrap();
                assert!((a as f64 - b).abs() <= 2e-6, "{name} step {} p[{i}]: mimic {a}, PyTorch {b}", t + 1);
            }
        }
    }
}
