//! The `policy:RUN` expert: a trained mimic policy loaded from a run folder.
//!
//! The kind of run is told by the file it holds:
//! - `policy.json`: a [`LearnedPolicy`] as written by [`LearnedPolicy::to_json`] (what BC and
//!   DAgger runs save; see [`crate::algos::dagger::DaggerTrainer::save`]). The expert acts with the
//!   policy's mode (argmax or mean) on the observation.
//! - `model.safetensors`: a Q-network written by [`crate::approx::nn::save_net`] with a
//!   [`NetKind::QNetwork`] header (what DQN, FQI and online-Q runs save). The expert acts greedily,
//!   `a* = argmax_a Q(s, a)` (first maximum on ties, as `torch.argmax`), through the header's
//!   [`ObsEncoder`] and the cheap single-observation path [`Model::predict_one`].
//!
//! The path may also name either file itself. Loading checks that the policy or network was
//! trained for this env (its recorded env id, and its observation and action spaces), so that a
//! run for another env is a clear error, and a folder with neither file is an error naming the
//! folder and the files looked for. Tabular and linear value runs (`weights.safetensors`, from
//! `mimic train sarsa|q-learning|expected-sarsa`) are not experts here: their file format belongs to
//! the command-line tool, and loading one says so.

use std::path::{Path, PathBuf};

use super::{Expert, ExpertError};
use crate::approx::nn::{argmax, load_net, AnyModel, LoadedNet, Model, NetKind, ObsEncoder};
use crate::approx::policy::LearnedPolicy;
use crate::env::{Action, EnvSpec, Simulator, Space};
use crate::rng::Rng;

/// File name of the policy in a BC or DAgger run folder.
pub const POLICY_FILE: &str = "policy.json";
/// File name of the Q-network in a DQN, FQI or online-Q run folder.
pub const Q_NETWORK_FILE: &str = "model.safetensors";
/// File name of the weights of a tabular or linear value run (not loadable as an expert).
pub const VALUE_WEIGHTS_FILE: &str = "weights.safetensors";

/// How the saved expert acts.
enum Acting {
    /// The mode of a learned policy.
    Policy(LearnedPolicy),
    /// Greedy in a Q-network: `argmax_a Q(s, a)`. `features` and `q` are reused buffers.
    Greedy {
        model: AnyModel,
        encoder: ObsEncoder,
        algorithm: Option<String>,
        features: Vec<f32>,
        q: Vec<f32>,
    },
}

/// A saved policy (BC, DAgger) or Q-network (DQN, FQI, online-Q) used as an expert.
pub struct PolicyExpert {
    acting: Acting,
    path: PathBuf,
}

impl PolicyExpert {
    /// Load the policy or Q-network of the run folder `run` (or the file `run`) for an env of
    /// `spec` (see the module docs for the files looked for).
    pub fn load(run: &Path, spec: &EnvSpec) -> Result<Self, ExpertError> {
        let file = if run.is_dir() {
            let (policy, net) = (run.join(POLICY_FILE), run.join(Q_NETWORK_FILE));
            if policy.is_file() {
                policy
            } else if net.is_file() {
                net
            } else {
                let why = if run.join(VALUE_WEIGHTS_FILE).is_file() {
                    format!(
                        "it holds {VALUE_WEIGHTS_FILE}, a tabular or linear value run (mimic train \
                         sarsa|q-learning|expected-sarsa), which cannot be used as an expert; \
                         an expert run holds {POLICY_FILE} (BC, DAgger) or {Q_NETWORK_FILE} (DQN, FQI, online-Q)"
                    )
                } else {
                    format!(
                        "found neither {POLICY_FILE} (a BC or DAgger run) nor {Q_NETWORK_FILE} (a DQN, FQI \
                         or online-Q run) in the folder"
                    )
                };
                return Err(ExpertError::Load { path: run.to_path_buf(), why });
            }
        } else {
            run.to_path_buf()
        };
        let err = |why: String| ExpertError::Load { path: file.clone(), why };
        let is_net = file.extension().is_some_and(|e| e == "safetensors");
        let mut expert = if is_net {
            let net = load_net(&file).map_err(|e| err(error_chain(&e)))?;
            Self::greedy(net, spec)
        } else {
            let text = std::fs::read_to_string(&file).map_err(|e| err(e.to_string()))?;
            let policy = LearnedPolicy::from_json(&text).map_err(|e| err(e.to_string()))?;
            Self::new(policy, spec)
        }
        .map_err(|e| match e {
            ExpertError::Load { why, .. } => err(why),
            other => other,
        })?;
        expert.path = file;
        Ok(expert)
    }

    /// Use `policy` as an expert for an env of `spec`, checking that it was trained for it.
    pub fn new(policy: LearnedPolicy, spec: &EnvSpec) -> Result<Self, ExpertError> {
        let err = |why: String| ExpertError::Load { path: PathBuf::new(), why };
        if let Some(id) = policy.env_id() {
            if id != spec.id {
                return Err(err(format!("the policy was trained on {id}, not {}", spec.id)));
            }
        }
        if policy.observation_space() != &spec.observation_space
            || policy.action_space() != &spec.action_space
        {
            return Err(err(format!(
                "the policy's spaces {} → {} are not {}'s {} → {}",
                policy.observation_space(),
                policy.action_space(),
                spec.id,
                spec.observation_space,
                spec.action_space
            )));
        }
        Ok(Self { acting: Acting::Policy(policy), path: PathBuf::new() })
    }

    /// Act greedily in the Q-network `net` in an env of `spec`, checking that it is a Q-network
    /// trained for that env (id, spaces) with one output per action.
    pub fn greedy(net: LoadedNet, spec: &EnvSpec) -> Result<Self, ExpertError> {
        let err = |why: String| ExpertError::Load { path: PathBuf::new(), why };
        if net.header.kind != NetKind::QNetwork {
            return Err(err(format!(
                "the network is a {:?} network, not a Q-network (an expert needs {POLICY_FILE} or a Q-network)",
                net.header.kind
            )));
        }
        net.check_env(spec).map_err(|e| err(e.to_string()))?;
        let n = match &spec.action_space {
            Space::Discrete(d) => d.n(),
            other => {
                return Err(err(format!(
                    "a Q-network acts in Discrete action spaces, but {} has {other}",
                    spec.id
                )))
            }
        };
        if net.model.output_dim() != n {
            return Err(err(format!(
                "the Q-network has {} outputs, but {} has {n} actions",
                net.model.output_dim(),
                spec.id
            )));
        }
        let LoadedNet { header, model } = net;
        let features = vec![0.0; header.encoder.feature_dim()];
        Ok(Self {
            acting: Acting::Greedy {
                model,
                encoder: header.encoder,
                algorithm: header.algorithm,
                features,
                q: vec![0.0; n],
            },
            path: PathBuf::new(),
        })
    }
}

/// An error with its sources, on one line.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

impl Expert for PolicyExpert {
    fn label(&mut self, _sim: &dyn Simulator, obs: &[f32], _rng: &mut Rng) -> Result<Action, ExpertError> {
        Ok(match &mut self.acting {
            Acting::Policy(p) => p.act_mode(obs),
            Acting::Greedy { model, encoder, features, q, .. } => {
                // a* = argmax_a Q(s, a), on the encoded observation.
                match encoder {
                    ObsEncoder::Identity { .. } => model.predict_one(obs, q),
                    ObsEncoder::OneHot { .. } => {
                        encoder.encode(obs, features);
                        model.predict_one(features, q)
                    }
                }
                Action::Discrete(argmax(q))
            }
        })
    }
    fn name(&self) -> String {
        match &self.acting {
            Acting::Policy(_) => format!("policy:{}", self.path.display()),
            Acting::Greedy { algorithm, .. } => format!(
                "policy:{} (greedy in a {} Q-network)",
                self.path.display(),
                algorithm.as_deref().unwrap_or("saved")
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::approx::nn::{save_net, Activation, MlpSpec, ModelSpec, NetHeader};
    use crate::env::Env;

    /// A random [4 → 16 → 2] Q-network for CartPole-v1, saved as a DQN run's model.
    fn cartpole_run(dir: &Path) -> AnyModel {
        let env = crate::envs::make("CartPole-v1").unwrap();
        let spec = env.spec().clone();
        let mlp = MlpSpec { input: 4, hidden: vec![16], output: 2, activation: Activation::Tanh };
        let model = AnyModel::new(&ModelSpec::Mlp(mlp), &mut crate::rng::split(7, "test")).unwrap();
        let mut header =
            NetHeader::new(NetKind::QNetwork, model.spec(), ObsEncoder::Identity { dim: 4 }).with_env(&spec);
        header.algorithm = Some("dqn".into());
        save_net(&dir.join(Q_NETWORK_FILE), &header, &model).unwrap();
        model
    }

    #[test]
    fn a_q_network_run_labels_argmax_q() {
        let dir = tempfile::tempdir().unwrap();
        let model = cartpole_run(dir.path());
        let mut env = crate::envs::make("CartPole-v1").unwrap();
        let mut expert = PolicyExpert::load(dir.path(), env.spec()).unwrap();
        assert!(
            expert.name().contains("model.safetensors") && expert.name().contains("dqn"),
            "{}",
            expert.name()
        );
        let mut rng = crate::rng::split(0, "test");
        let mut obs = vec![0.0; 4];
        let mut q = vec![0.0; 2];
        let mut counts = [0usize; 2];
        for seed in 0..40u64 {
            env.reset(Some(seed), &mut obs).unwrap();
            // Spread the states so that both actions win somewhere.
            for o in obs.iter_mut() {
                *o *= 40.0;
            }
            let a = expert.label(&*env, &obs, &mut rng).unwrap();
            model.predict_one(&obs, &mut q);
            let want = if q[1] > q[0] { 1 } else { 0 };
            // The single-observation path agrees with the batched forward pass.
            let mut batch = Vec::new();
            model.predict(&obs, 1, &mut batch).unwrap();
            assert!(q.iter().zip(&batch).all(|(a, b)| (a - b).abs() < 1e-4), "{q:?} vs {batch:?}");
            assert_eq!(a, Action::Discrete(want), "Q = {q:?} at {obs:?}");
            counts[want] += 1;
        }
        assert!(counts[0] > 0 && counts[1] > 0, "both actions should be chosen somewhere: {counts:?}");
        // The file itself loads too.
        assert!(PolicyExpert::load(&dir.path().join(Q_NETWORK_FILE), env.spec()).is_ok());
    }

    #[test]
    fn wrong_env_or_missing_files_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        cartpole_run(dir.path());
        let mc = crate::envs::make("MountainCar-v0").unwrap();
        let e = PolicyExpert::load(dir.path(), mc.spec()).err().unwrap().to_string();
        assert!(
            e.contains("CartPole-v1") && e.contains("MountainCar-v0") && e.contains("model.safetensors"),
            "{e}"
        );
        let empty = tempfile::tempdir().unwrap();
        let cp = crate::envs::make("CartPole-v1").unwrap();
        let e = PolicyExpert::load(empty.path(), cp.spec()).err().unwrap().to_string();
        assert!(
            e.contains(&empty.path().display().to_string())
                && e.contains(POLICY_FILE)
                && e.contains(Q_NETWORK_FILE),
            "{e}"
        );
        std::fs::write(empty.path().join(VALUE_WEIGHTS_FILE), b"x").unwrap();
        let e = PolicyExpert::load(empty.path(), cp.spec()).err().unwrap().to_string();
        assert!(e.contains(VALUE_WEIGHTS_FILE) && e.contains("sarsa"), "{e}");
    }
}
