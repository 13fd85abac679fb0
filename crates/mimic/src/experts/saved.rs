//! The `policy:RUN` expert: a trained mimic policy loaded from a run folder.
//!
//! The kind of run is told by the file it holds:
//! - `policy.json`: a [`LearnedPolicy`] as written by [`LearnedPolicy::to_json`] (what BC and
//!   DAgger runs save; see [`crate::algos::dagger::DaggerTrainer::save`]). The expert acts with the
//!   policy's mode (argmax or mean) on the observation.
//! - `model.safetensors`: a Q-network written by [`crate::nn::save_net`] with a
//!   [`NetKind::QNetwork`] header (what DQN, FQI and online-Q runs save). The expert acts greedily,
//!   `a* = argmax_a Q(s, a)` (first maximum on ties, as `torch.argmax`), through the header's
//!   [`ObsEncoder`] and the cheap single-observation path [`Model::predict_one`].
//! - `weights.safetensors`: a tabular or linear Q function written by
//!   [`crate::value::weights::weights_bytes`] (what `mimic train sarsa|q-learning|expected-sarsa`
//!   saves). The expert acts greedily, `a* = argmax_a q̂(s, a)` (lowest index on ties, as
//!   [`QFunction::greedy`]).
//!
//! - `fitted_q.safetensors`: a non-parametric Q-function (extra-trees, forest, k-NN, kernel
//!   averager) written by [`FittedQ::to_bytes`] (what `mimic train fqi --approx extra-trees|...`
//!   saves; the format is in [`crate::value::fitted_q`]). The expert acts greedily,
//!   `a* = argmax_a Q̂(s, a)` (first maximum on ties).
//!
//! The path may also name one of these files itself (a `.safetensors` file is told apart by its
//! metadata). Loading checks that the policy, network or weights were trained for this env (the
//! recorded env id, and the observation and action spaces), so that a run for another env is a
//! clear error naming both ids, and a folder with none of the files is an error naming the folder
//! and the files looked for.
//!
//! A loaded run is also a [`Policy`] (deterministic: it ignores the generator), so the same loader
//! serves experts (`--expert policy:RUN`), rollouts (`mimic rollout --policy policy:RUN`) and
//! evaluation (`mimic eval`).

use std::path::{Path, PathBuf};

use super::{Expert, ExpertError};
use crate::value::fitted_q::{FittedQ, FITTED_Q_FILE};
use crate::nn::{load_net_bytes, AnyModel, LoadedNet, Model, NetKind, ObsEncoder};
use crate::policy::LearnedPolicy;
use crate::value::weights::{is_weights_file, load_weights_bytes, SavedQ};
use crate::value::{FeatureSpec, QFunction};
use crate::env::{Action, EnvSpec, Simulator, Space};
use crate::numeric::argmax;
use crate::env::Policy;
use crate::rng::Rng;

/// File name of the policy in a BC or DAgger run folder.
pub const POLICY_FILE: &str = "policy.json";
/// File name of the Q-network in a DQN, FQI or online-Q run folder.
pub const Q_NETWORK_FILE: &str = "model.safetensors";
/// File name of the weights of a tabular or linear value run (SARSA, Q-learning, Expected Sarsa).
pub const VALUE_WEIGHTS_FILE: &str = crate::value::weights::WEIGHTS_FILE;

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
    /// Greedy in a fitted (tree, k-NN, kernel) Q-function: `argmax_a Q̂(s, a)`.
    Fitted { q: Box<FittedQ>, algorithm: Option<String>, values: Vec<f32> },
    /// Greedy in a tabular or linear Q function: `argmax_a q̂(s, a)`.
    Value { q: Box<dyn QFunction>, approx: FeatureSpec, algorithm: Option<String> },
}

/// A saved policy (BC, DAgger), Q-network (DQN, FQI, online-Q) or tabular/linear Q function
/// (SARSA, Q-learning, Expected Sarsa) used as an expert or as a [`Policy`].
pub struct PolicyExpert {
    acting: Acting,
    path: PathBuf,
}

impl PolicyExpert {
    /// Load the policy or Q-network of the run folder `run` (or the file `run`) for an env of
    /// `spec` (see the module docs for the files looked for).
    pub fn load(run: &Path, spec: &EnvSpec) -> Result<Self, ExpertError> {
        let file = if run.is_dir() {
            match [POLICY_FILE, Q_NETWORK_FILE, VALUE_WEIGHTS_FILE, FITTED_Q_FILE]
                .map(|f| run.join(f))
                .into_iter()
                .find(|p| p.is_file())
            {
                Some(file) => file,
                None => {
                    let why = format!(
                        "found none of {POLICY_FILE} (a BC or DAgger run), {Q_NETWORK_FILE} (a DQN, FQI \
                         or online-Q run), {VALUE_WEIGHTS_FILE} (a sarsa, q-learning or expected-sarsa \
                         run) or {FITTED_Q_FILE} (an FQI run with trees, k-NN or a kernel) in the folder"
                    );
                    return Err(ExpertError::Load { path: run.to_path_buf(), why });
                }
            }
        } else {
            run.to_path_buf()
        };
        let err = |why: String| ExpertError::Load { path: file.clone(), why };
        let is_safetensors = file.extension().is_some_and(|e| e == "safetensors");
        let mut expert = if is_safetensors {
            let bytes = std::fs::read(&file).map_err(|e| err(e.to_string()))?;
            if FittedQ::is_fitted_q_file(&bytes) {
                let (q, algorithm) = FittedQ::from_bytes(&bytes, spec).map_err(err)?;
                let values = vec![0.0; crate::nn::QNetwork::n_actions(&q)];
                Ok(Self {
                    acting: Acting::Fitted { q: Box::new(q), algorithm, values },
                    path: PathBuf::new(),
                })
            } else if is_weights_file(&bytes) {
                let saved =
                    load_weights_bytes(&bytes, &file.display().to_string(), spec).map_err(|e| match e {
                        crate::value::weights::WeightsError::Invalid { why, .. } => err(why),
                        other => err(other.to_string()),
                    })?;
                Ok(Self::value(saved))
            } else {
                let net = load_net_bytes(&bytes).map_err(|e| err(error_chain(&e)))?;
                Self::greedy(net, spec)
            }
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

    /// Act greedily in a tabular or linear Q function read by
    /// [`crate::value::weights::load_weights`] (which checked it against the env).
    pub fn value(saved: SavedQ) -> Self {
        let SavedQ { q, approx, algo, .. } = saved;
        Self { acting: Acting::Value { q, approx, algorithm: algo }, path: PathBuf::new() }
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

impl PolicyExpert {
    /// The saved policy's action for `obs`: its mode, or the greedy action of its Q function.
    /// Errors only on an observation the approximator refuses (wrong length, a state index
    /// outside `Discrete(n)`, a non-finite component for linear features).
    pub fn act(&mut self, obs: &[f32]) -> Result<Action, ExpertError> {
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
            Acting::Fitted { q, values, .. } => {
                crate::nn::QNetwork::q_values(&**q, obs, values);
                Action::Discrete(argmax(values))
            }
            // a* = argmax_a q̂(s, a)
            Acting::Value { q, .. } => Action::Discrete(q.greedy(obs).map_err(|e| ExpertError::Act {
                expert: format!("policy:{}", self.path.display()),
                why: format!("the Q function refuses observation {obs:?}: {e}"),
            })?),
        })
    }

    /// The saved Q function of a tabular or linear value run (`None` for other runs), e.g. to
    /// draw its greedy policy on a map.
    pub fn q_function(&mut self) -> Option<&mut dyn QFunction> {
        match &mut self.acting {
            Acting::Value { q, .. } => Some(&mut **q),
            _ => None,
        }
    }

    /// The approximator spec of a tabular or linear value run (`None` for other runs).
    pub fn approx(&self) -> Option<&FeatureSpec> {
        match &self.acting {
            Acting::Value { approx, .. } => Some(approx),
            _ => None,
        }
    }
}

impl Expert for PolicyExpert {
    fn label(&mut self, _sim: &dyn Simulator, obs: &[f32], _rng: &mut Rng) -> Result<Action, ExpertError> {
        self.act(obs)
    }
    fn name(&self) -> String {
        match &self.acting {
            Acting::Policy(_) => format!("policy:{}", self.path.display()),
            Acting::Greedy { algorithm, .. } => format!(
                "policy:{} (greedy in a {} Q-network)",
                self.path.display(),
                algorithm.as_deref().unwrap_or("saved")
            ),
            Acting::Fitted { q, algorithm, .. } => format!(
                "policy:{} (greedy in a {} {} Q-function)",
                self.path.display(),
                algorithm.as_deref().unwrap_or("saved"),
                q.settings().regressor.name()
            ),
            Acting::Value { approx, algorithm, .. } => format!(
                "policy:{} (greedy in a {} {approx} Q function)",
                self.path.display(),
                algorithm.as_deref().unwrap_or("saved")
            ),
        }
    }
}

/// The adapter from the saved-run loader to [`Policy`]: a loaded run acts deterministically
/// ([`PolicyExpert::act`]) and ignores the generator.
///
/// # Panics
/// If the saved Q function refuses an observation. Loading checked the approximator against the
/// env's observation space, so this happens only for observations the env cannot produce (a
/// non-finite component, a state index outside the space).
impl Policy for PolicyExpert {
    fn act(&mut self, obs: &[f32], _rng: &mut Rng) -> Action {
        PolicyExpert::act(self, obs).unwrap_or_else(|e| panic!("{e}"))
    }
    fn name(&self) -> String {
        Expert::name(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{save_net, Activation, MlpSpec, ModelSpec, NetHeader};
    use crate::value::weights::weights_bytes;
    use crate::value::TabularQ;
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
            Expert::name(&expert).contains("model.safetensors") && Expert::name(&expert).contains("dqn"),
            "{}",
            Expert::name(&expert)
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
        assert!(e.contains(VALUE_WEIGHTS_FILE) && e.contains("sarsa"), "{e}");
    }

    /// A tabular Q function for FrozenLake-v1, saved as a q-learning run's weights: action
    /// `s % 4` is best in state `s`.
    fn frozen_lake_run(dir: &Path) -> TabularQ {
        let env = crate::envs::make("FrozenLake-v1").unwrap();
        let mut q = TabularQ::new(16, 4, 0.0).unwrap();
        for s in 0..16 {
            q.update(&[s as f32], s % 4, 1.0, 1.0).unwrap();
        }
        let bytes = weights_bytes(&q, &FeatureSpec::Tabular, None, env.spec(), "q-learning").unwrap();
        std::fs::write(dir.join(VALUE_WEIGHTS_FILE), bytes).unwrap();
        q
    }

    #[test]
    fn a_value_run_acts_greedily_as_expert_and_policy() {
        let dir = tempfile::tempdir().unwrap();
        let mut q = frozen_lake_run(dir.path());
        let env = crate::envs::make("FrozenLake-v1").unwrap();
        let mut expert = PolicyExpert::load(dir.path(), env.spec()).unwrap();
        let name = Expert::name(&expert);
        assert!(
            name.contains(VALUE_WEIGHTS_FILE) && name.contains("q-learning") && name.contains("tabular"),
            "{name}"
        );
        assert_eq!(expert.approx(), Some(&FeatureSpec::Tabular));
        let mut rng = crate::rng::split(0, "test");
        for s in 0..16 {
            let obs = [s as f32];
            let want = Action::Discrete(q.greedy(&obs).unwrap());
            assert_eq!(want, Action::Discrete(s % 4));
            assert_eq!(expert.label(&*env, &obs, &mut rng).unwrap(), want);
            assert_eq!(Policy::act(&mut expert, &obs, &mut rng), want);
        }
        // An observation the table refuses is an error, not a panic, on the expert path.
        let e = expert.label(&*env, &[16.0], &mut rng).err().unwrap().to_string();
        assert!(e.contains("16"), "{e}");
        // The file itself loads too, and the Q function is reachable.
        let mut by_file = PolicyExpert::load(&dir.path().join(VALUE_WEIGHTS_FILE), env.spec()).unwrap();
        assert_eq!(by_file.q_function().unwrap().params(), q.params());
        // Another env (same spaces, other id) is refused naming both ids and the file.
        let other = crate::envs::make("FrozenLakeNotSlippery-v1").unwrap();
        let e = PolicyExpert::load(dir.path(), other.spec()).err().unwrap().to_string();
        assert!(
            e.contains("FrozenLake-v1")
                && e.contains("FrozenLakeNotSlippery-v1")
                && e.contains(VALUE_WEIGHTS_FILE),
            "{e}"
        );
        let taxi = crate::envs::make("CliffWalking-v0").unwrap();
        let e = PolicyExpert::load(dir.path(), taxi.spec()).err().unwrap().to_string();
        assert!(e.contains("FrozenLake-v1") && e.contains("CliffWalking-v0"), "{e}");
    }
}
