//! Policy files: JSON (`policy.json`) and safetensors (`policy.safetensors`), with every invariant
//! checked on reading and files from before the shared stack (weights `[d_out, d_in]`) converted.

use serde::Deserialize;

use super::*;
use crate::env::Space;
use crate::nn::Loss;

/// What a policy file holds; [`LearnedPolicy`] is read through it (old layouts are converted and
/// every invariant is checked: see [`LearnedPolicy::from_json`]).
#[derive(Deserialize)]
pub(super) struct PolicyRepr {
    class: PolicyClass,
    loss: Loss,
    observation_space: Space,
    action_space: Space,
    env_id: Option<String>,
    features: Features,
    sizes: Vec<usize>,
    params: Vec<f32>,
    stochastic: bool,
    #[serde(default)]
    layout_version: u32,
}

/// Key of the policy description in a safetensors file's metadata.
pub const SAFETENSORS_KEY: &str = "mimic_policy";

impl TryFrom<PolicyRepr> for LearnedPolicy {
    type Error = String;
    fn try_from(r: PolicyRepr) -> Result<Self, String> {
        let inconsistent = |why: String| format!("saved policy is inconsistent: {why}");
        if r.layout_version > POLICY_LAYOUT_VERSION {
            return Err(format!(
                "policy layout_version {} is newer than this mimic ({POLICY_LAYOUT_VERSION}): upgrade mimic",
                r.layout_version
            ));
        }
        let head = PolicyHead::for_loss(r.loss, &r.action_space).ok_or_else(|| {
            inconsistent(format!("loss {:?} does not fit the action space {}", r.loss, r.action_space))
        })?;
        let mut p = LearnedPolicy {
            class: r.class,
            loss: r.loss,
            observation_space: r.observation_space,
            action_space: r.action_space,
            env_id: r.env_id,
            features: r.features,
            sizes: r.sizes,
            params: r.params,
            stochastic: r.stochastic,
            layout_version: POLICY_LAYOUT_VERSION,
            head: PolicyHeadSlot(head),
            net: NetSlot::default(),
            scratch: Scratch::default(),
        };
        p.check_invariants().map_err(inconsistent)?;
        p.net = NetSlot::build(&p.class, p.features.width(), p.n_outputs()).map_err(inconsistent)?;
        if r.layout_version == 0 {
            // Written before the shared stack: each weight was stored [d_out, d_in]; transpose.
            let mut off = 0;
            for w in p.sizes.clone().windows(2) {
                let (ni, no) = (w[0], w[1]);
                let old = p.params[off..off + ni * no].to_vec();
                for o in 0..no {
                    for i in 0..ni {
                        p.params[off + i * no + o] = old[o * ni + i];
                    }
                }
                off += ni * no + no;
            }
        }
        Ok(p)
    }
}

impl LearnedPolicy {
    /// Write the policy as JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a policy serialises")
    }

    /// Read a policy written by [`to_json`](Self::to_json) (by this mimic, or by one from before
    /// the shared stack: its weights are converted), checking its invariants: layer sizes that fit
    /// the spaces, the features and the class, a parameter count that fits the sizes, a loss that
    /// fits the action space and finite feature scaling. Anything else is an error (never a panic,
    /// and never a policy that would panic when it acts).
    pub fn from_json(text: &str) -> Result<Self, PolicyError> {
        serde_json::from_str(text).map_err(|e| PolicyError::Load(format!("not a mimic policy: {e}")))
    }

    /// Everything [`from_json`](Self::from_json) checks.
    fn check_invariants(&self) -> Result<(), String> {
        let sizes = &self.sizes;
        if sizes.len() < 2 || sizes.contains(&0) {
            return Err(format!("layer sizes {sizes:?} need an input and an output, none of width 0"));
        }
        let n_in = match (&self.features, &self.observation_space) {
            (Features::OneHot(n), Space::Discrete(d)) if *n == d.n() => *n,
            (Features::Standardize { mean, inv_std }, Space::Box(b))
                if mean.len() == b.dim() && inv_std.len() == b.dim() =>
            {
                if mean.iter().chain(inv_std).any(|x| !x.is_finite()) {
                    return Err("feature scaling has a non-finite number".into());
                }
                mean.len()
            }
            _ => return Err(format!("features do not fit the observation space {}", self.observation_space)),
        };
        let n_out = match &self.action_space {
            Space::Discrete(d) => d.n(),
            Space::Box(b) => b.dim(),
        };
        // The dense layers' input: the encoded observation, or for a CNN its convolution
        // features joined with the vector part.
        let (dense_in, n_conv) = match &self.class {
            PolicyClass::Cnn { .. } => {
                let net = NetSlot::build(&self.class, n_in, n_out)?;
                let NetSlot::Cnn(c) = &net else { unreachable!("a CNN class builds a CNN") };
                (c.mlp().input_dim(), c.n_conv_params())
            }
            _ => (n_in, 0),
        };
        if sizes[0] != dense_in || sizes[sizes.len() - 1] != n_out {
            return Err(format!(
                "layer sizes {sizes:?} do not start at {dense_in} inputs and end at {n_out} outputs"
            ));
        }
        match &self.class {
            PolicyClass::Linear if sizes.len() == 2 => {}
            PolicyClass::Mlp { hidden } | PolicyClass::Cnn { hidden, .. }
                if hidden[..] == sizes[1..sizes.len() - 1] => {}
            c => return Err(format!("layer sizes {sizes:?} do not fit the class {c:?}")),
        }
        if !loss_fits(self.loss, &self.action_space) {
            return Err(format!("loss {:?} does not fit the action space {}", self.loss, self.action_space));
        }
        let mut want = n_conv;
        for w in sizes.windows(2) {
            want = w[0]
                .checked_mul(w[1])
                .and_then(|x| x.checked_add(w[1]))
                .and_then(|x| x.checked_add(want))
                .ok_or_else(|| format!("layer sizes {sizes:?} overflow"))?;
        }
        if self.loss == Loss::GaussianNll {
            want = want.checked_add(n_out).ok_or_else(|| format!("layer sizes {sizes:?} overflow"))?;
        }
        if self.params.len() != want {
            return Err(format!("{} parameters, the layer sizes {sizes:?} need {want}", self.params.len()));
        }
        Ok(())
    }

    /// The policy as a safetensors file: one `params` tensor (f32, little-endian; the flat layout
    /// documented on the struct) and, in the metadata under [`SAFETENSORS_KEY`], the JSON of
    /// everything else (class, loss, spaces, env id, feature scaling, layer sizes, layout
    /// version), plus `mimic_version`, so the file describes itself.
    pub fn to_safetensors(&self) -> Result<Vec<u8>, PolicyError> {
        let mut desc: serde_json::Value =
            serde_json::to_value(self).map_err(|e| PolicyError::Load(e.to_string()))?;
        desc["params"] = serde_json::Value::Array(Vec::new());
        let desc = desc.to_string();
        let bytes: Vec<u8> = self.params.iter().flat_map(|p| p.to_le_bytes()).collect();
        let view =
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![self.params.len()], &bytes)
                .map_err(|e| PolicyError::Load(e.to_string()))?;
        let meta = std::collections::BTreeMap::from([
            (SAFETENSORS_KEY.to_string(), desc),
            ("mimic_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ]);
        // Sorted header keys: the same policy gives the same bytes in every process.
        crate::data::tensor_io::safetensors_bytes(vec![("params".to_string(), view)], &meta)
            .map_err(PolicyError::Load)
    }

    /// Read a policy written by [`to_safetensors`](Self::to_safetensors) (old layouts are converted,
    /// as for [`from_json`](Self::from_json)), checking its invariants.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self, PolicyError> {
        crate::data::tensor_io::guard_load(|| Self::from_safetensors_inner(bytes), PolicyError::Load)?
    }

    fn from_safetensors_inner(bytes: &[u8]) -> Result<Self, PolicyError> {
        let bad = |w: String| PolicyError::Load(format!("not a mimic policy file: {w}"));
        let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| bad(e.to_string()))?;
        let desc = meta
            .metadata()
            .as_ref()
            .and_then(|m| m.get(SAFETENSORS_KEY))
            .ok_or_else(|| bad(format!("no '{SAFETENSORS_KEY}' entry in the metadata")))?
            .clone();
        let tensors = safetensors::SafeTensors::deserialize(bytes).map_err(|e| bad(e.to_string()))?;
        let t = tensors.tensor("params").map_err(|e| bad(e.to_string()))?;
        if t.dtype() != safetensors::Dtype::F32 {
            return Err(bad(format!("params has dtype {:?}, expected F32", t.dtype())));
        }
        let params: Vec<f32> =
            t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        let mut v: serde_json::Value = serde_json::from_str(&desc).map_err(|e| bad(e.to_string()))?;
        if !v.is_object() {
            return Err(bad("the policy description is not a JSON object".into()));
        }
        v["params"] = serde_json::to_value(params).map_err(|e| bad(e.to_string()))?;
        // Same conversion and invariant checks as JSON loading.
        serde_json::from_value(v).map_err(|e| bad(e.to_string()))
    }
}
