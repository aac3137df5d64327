//! A PPO actor as an ONNX model, for running a trained policy outside this process
//! (onnxruntime from Python, a ROS node in C++): the observation normaliser folded in,
//! one named output per action head. `docs/DEPLOYMENT.md` shows how to run it.
//!
//! The graph (opset [`OPSET`], IR version [`IR_VERSION`]):
//!
//! ```text
//! observation  float[batch, obs_len]            (the simulator's raw observation)
//!   Cast→double, Sub obs_mean, Div obs_std, Clip ±clip_obs, Cast→float
//!                                               (only when the policy normalises)
//!   MatMul actor.<l>.weight, Add actor.<l>.bias, Relu|Tanh   (per layer, none after the last)
//!   logits       float[batch, Σ action_dims]
//!   Split axis 1 → <head>  float[batch, action_dims[h]]   (one output per head)
//! ```
//!
//! The normaliser runs in `f64`, as [`crate::normalize::RunningMeanStd::normalize`]
//! does (`obs_std` is `√(var + ε)` in `f64`), so the network sees bit-identical
//! inputs; only the matrix products' summation order can differ from candle's.
//!
//! The protobuf is written by hand (the dozen messages and fields of `onnx.proto` this
//! graph needs; the engine's TensorBoard writer does the same): no code generator, no
//! `protoc`, no new dependency for a few hundred bytes of framing. Repeated scalars are
//! written unpacked, which every protobuf reader accepts.

use crate::error::{config_err, Result};
use crate::learner::Learner;
use crate::nets::Activation;
use crate::normalize::EPSILON;
use crate::ppo::Ppo;

/// The ONNX operator set the graph uses.
pub const OPSET: i64 = 13;
/// The ONNX IR version of the model (the one that goes with opset 13).
pub const IR_VERSION: i64 = 7;
/// The name of the model's one input.
pub const INPUT: &str = "observation";
/// The name of the intermediate tensor holding every head's logits side by side.
pub const LOGITS: &str = "logits";

// onnx.proto's TensorProto.DataType values used here.
const FLOAT: i64 = 1;
const INT64: i64 = 7;
const DOUBLE: i64 = 11;
// AttributeProto.AttributeType.INT.
const ATTR_INT: i64 = 2;

/// One protobuf message being written: its fields in order, as bytes.
#[derive(Default)]
struct Msg(Vec<u8>);

impl Msg {
    fn key(&mut self, field: u32, wire: u8) {
        self.varint(u64::from(field << 3 | u32::from(wire)));
    }

    fn varint(&mut self, mut v: u64) {
        while v >= 0x80 {
            self.0.push((v as u8) | 0x80);
            v >>= 7;
        }
        self.0.push(v as u8);
    }

    /// An `int64` / `int32` / enum field (negative values as ten-byte varints).
    fn int(mut self, field: u32, v: i64) -> Self {
        self.key(field, 0);
        self.varint(v as u64);
        self
    }

    /// A `bytes` / `string` / message field.
    fn bytes(mut self, field: u32, b: &[u8]) -> Self {
        self.key(field, 2);
        self.varint(b.len() as u64);
        self.0.extend_from_slice(b);
        self
    }

    fn str(self, field: u32, s: &str) -> Self {
        self.bytes(field, s.as_bytes())
    }

    fn msg(self, field: u32, m: Msg) -> Self {
        self.bytes(field, &m.0)
    }
}

/// `TensorProto`: dims (1), data_type (2), name (8), raw_data (9, little-endian).
fn tensor(name: &str, data_type: i64, dims: &[usize], raw: Vec<u8>) -> Msg {
    let m = dims.iter().fold(Msg::default(), |m, &d| m.int(1, d as i64));
    m.int(2, data_type).str(8, name).bytes(9, &raw)
}

fn f32_tensor(name: &str, dims: &[usize], values: &[f32]) -> Msg {
    let raw = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    tensor(name, FLOAT, dims, raw)
}

fn f64_tensor(name: &str, dims: &[usize], values: &[f64]) -> Msg {
    let raw = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    tensor(name, DOUBLE, dims, raw)
}

fn i64_tensor(name: &str, values: &[i64]) -> Msg {
    let raw = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    tensor(name, INT64, &[values.len()], raw)
}

/// `ValueInfoProto` of a float tensor `[batch, width]` (batch symbolic).
fn float_matrix(name: &str, width: usize, doc: &str) -> Msg {
    let batch = Msg::default().str(2, "batch");
    let cols = Msg::default().int(1, width as i64);
    let shape = Msg::default().msg(1, batch).msg(1, cols);
    let tensor_type = Msg::default().int(1, FLOAT).msg(2, shape);
    let ty = Msg::default().msg(1, tensor_type);
    Msg::default().str(1, name).msg(2, ty).str(3, doc)
}

/// `NodeProto`: inputs (1), outputs (2), name (3), op_type (4), attributes (5).
fn node(op: &str, inputs: &[&str], outputs: &[&str], attrs: &[(&str, i64)]) -> Msg {
    let mut m = inputs.iter().fold(Msg::default(), |m, i| m.str(1, i));
    m = outputs.iter().fold(m, |m, o| m.str(2, o));
    m = m.str(3, outputs[0]).str(4, op);
    for &(name, value) in attrs {
        // AttributeProto: name (1), i (3), type (20).
        let a = Msg::default().str(1, name).int(3, value).int(20, ATTR_INT);
        m = m.msg(5, a);
    }
    m
}

/// The ONNX model of any learner's policy: PPO only (its actor *is* the policy; the
/// off-policy learners act by arg-max over a joint Q or policy network, not per head).
pub fn export(learner: &Learner, heads: &[&str]) -> Result<Vec<u8>> {
    match learner {
        Learner::Ppo(ppo) => export_ppo(ppo, heads),
        other => Err(config_err!(
            "ONNX export supports PPO policies only; this checkpoint is {}",
            other.algorithm()
        )),
    }
}

/// The actor's logits for observation rows, as the exported model computes them
/// (PPO only, as [`export`]).
pub fn logits(learner: &Learner, obs: &[f32]) -> Result<Vec<f32>> {
    match learner {
        Learner::Ppo(ppo) => ppo.logits(obs),
        other => Err(config_err!(
            "ONNX export supports PPO policies only; this checkpoint is {}",
            other.algorithm()
        )),
    }
}

/// Names the graph uses inside; a head may not take one.
fn is_internal(name: &str) -> bool {
    name == INPUT
        || name == LOGITS
        || name.starts_with("actor.")
        || name.starts_with("norm.")
        || name.starts_with("split.")
}

fn check_heads(heads: &[&str], dims: &[usize]) -> Result<()> {
    if heads.len() != dims.len() {
        return Err(config_err!(
            "{} head names given ({}) for a policy with {} action heads {dims:?}",
            heads.len(),
            heads.join(", "),
            dims.len()
        ));
    }
    for (i, h) in heads.iter().enumerate() {
        let ok = !h.is_empty()
            && h.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !ok || is_internal(h) {
            return Err(config_err!(
                "head name `{}` is not usable as an ONNX output: ASCII letters, digits, `_`, `-`, not `{INPUT}`, `{LOGITS}` or a name starting `actor.`, `norm.`, `split.`",
                h.escape_debug()
            ));
        }
        if heads[..i].contains(h) {
            return Err(config_err!("head name `{h}` is given twice"));
        }
    }
    Ok(())
}

/// The ONNX model (serialised `ModelProto`) of a PPO actor, its outputs named `heads`
/// (one per action head, in order).
pub fn export_ppo(ppo: &Ppo, heads: &[&str]) -> Result<Vec<u8>> {
    let dims = ppo.action_dims();
    check_heads(heads, dims)?;
    let obs_len = ppo.observation_len();
    let mut nodes = Vec::new();
    let mut inits = Vec::new();
    let mut current = INPUT.to_string();

    if let Some(rms) = &ppo.normalizer().obs {
        let clip = ppo.config().clip_obs;
        let std: Vec<f64> = rms.var.iter().map(|v| (v + EPSILON).sqrt()).collect();
        inits.push(f64_tensor("norm.mean", &[obs_len], &rms.mean));
        inits.push(f64_tensor("norm.std", &[obs_len], &std));
        inits.push(f64_tensor("norm.clip_min", &[], &[-clip]));
        inits.push(f64_tensor("norm.clip_max", &[], &[clip]));
        nodes.push(node("Cast", &[INPUT], &["norm.x64"], &[("to", DOUBLE)]));
        nodes.push(node(
            "Sub",
            &["norm.x64", "norm.mean"],
            &["norm.centred"],
            &[],
        ));
        nodes.push(node(
            "Div",
            &["norm.centred", "norm.std"],
            &["norm.scaled"],
            &[],
        ));
        nodes.push(node(
            "Clip",
            &["norm.scaled", "norm.clip_min", "norm.clip_max"],
            &["norm.clipped"],
            &[],
        ));
        nodes.push(node(
            "Cast",
            &["norm.clipped"],
            &["norm.out"],
            &[("to", FLOAT)],
        ));
        current = "norm.out".into();
    }

    let actor = ppo.actor();
    let params = actor.params();
    let values = params.to_host()?;
    let layers = values.len() / 2;
    for l in 0..layers {
        let (w, b) = (&params.names()[2 * l], &params.names()[2 * l + 1]);
        let (fan_in, fan_out) = (actor.sizes()[l], actor.sizes()[l + 1]);
        inits.push(f32_tensor(w, &[fan_in, fan_out], &values[2 * l]));
        inits.push(f32_tensor(b, &[fan_out], &values[2 * l + 1]));
        let product = format!("actor.{l}.matmul");
        nodes.push(node("MatMul", &[&current, w], &[&product], &[]));
        let last = l + 1 == layers;
        let sum = if last {
            LOGITS.to_string()
        } else {
            format!("actor.{l}.linear")
        };
        nodes.push(node("Add", &[&product, b], &[&sum], &[]));
        current = sum;
        if !last {
            let act = format!("actor.{l}.activation");
            let op = match actor.activation() {
                Activation::Relu => "Relu",
                Activation::Tanh => "Tanh",
            };
            nodes.push(node(op, &[&current], &[&act], &[]));
            current = act;
        }
    }
    if heads.len() == 1 {
        nodes.push(node("Identity", &[LOGITS], heads, &[]));
    } else {
        let sizes: Vec<i64> = dims.iter().map(|&d| d as i64).collect();
        inits.push(i64_tensor("split.sizes", &sizes));
        nodes.push(node(
            "Split",
            &[LOGITS, "split.sizes"],
            heads,
            &[("axis", 1)],
        ));
    }

    let mut graph = Msg::default();
    graph = nodes.into_iter().fold(graph, |g, n| g.msg(1, n));
    graph = graph.str(2, "ogr_policy_actor");
    graph = inits.into_iter().fold(graph, |g, t| g.msg(5, t));
    graph = graph.str(
        10,
        "PPO actor of OGR: raw observation in, each action head's logits out; greedy action = arg-max per head",
    );
    graph = graph.msg(
        11,
        float_matrix(
            INPUT,
            obs_len,
            "the simulator's raw observation (not normalised)",
        ),
    );
    for (h, &d) in heads.iter().zip(dims) {
        graph = graph.msg(12, float_matrix(h, d, "logits of this action head"));
    }

    let head_list: Vec<String> = heads
        .iter()
        .zip(dims)
        .map(|(h, d)| format!("{h}:{d}"))
        .collect();
    let meta = [
        ("ogr.observation_len", obs_len.to_string()),
        ("ogr.heads", head_list.join(",")),
        ("ogr.env_steps", ppo.env_steps().to_string()),
    ];
    let opset = Msg::default().str(1, "").int(2, OPSET);
    let mut model = Msg::default()
        .int(1, IR_VERSION)
        .str(2, "ogr")
        .str(3, env!("CARGO_PKG_VERSION"))
        .msg(7, graph)
        .msg(8, opset);
    for (k, v) in meta {
        model = model.msg(14, Msg::default().str(1, k).str(2, &v));
    }
    Ok(model.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Dqn, DqnConfig, PpoConfig};

    #[test]
    fn varints_are_little_endian_base_128() {
        let m = Msg::default().int(1, 300);
        assert_eq!(m.0, [0x08, 0xac, 0x02]);
        let m = Msg::default().int(2, -1);
        assert_eq!(m.0.len(), 11, "key + ten bytes");
        let m = Msg::default().str(3, "ab");
        assert_eq!(m.0, [0x1a, 2, b'a', b'b']);
    }

    #[test]
    fn head_names_must_fit_the_policy() {
        let ppo = Ppo::new(PpoConfig::cleanrl(), 4, &[2, 3], 1).unwrap();
        let msg = |heads: &[&str]| export_ppo(&ppo, heads).unwrap_err().to_string();
        assert!(msg(&["a"]).contains("1 head names given (a) for a policy with 2"));
        assert!(msg(&["a", "a"]).contains("`a` is given twice"));
        assert!(msg(&["a", "logits"]).contains("`logits` is not usable"));
        assert!(msg(&["a", "b c"]).contains("`b c` is not usable"));
        let model = export_ppo(&ppo, &["a", "b"]).unwrap();
        assert!(model.windows(5).any(|w| w == b"Split"));
    }

    #[test]
    fn only_ppo_exports() {
        let dqn = Learner::Dqn(Box::new(
            Dqn::new(DqnConfig::cleanrl(), 4, &[2], 1).unwrap(),
        ));
        let e = export(&dqn, &["a"]).unwrap_err().to_string();
        assert!(
            e.contains("PPO policies only; this checkpoint is dqn"),
            "{e}"
        );
    }
}
