//! Fast twin of [`crate::encoder`]: the agent encoder on the observed steps of the real agents
//! only, each agent's steps one run of rows. An unobserved step is masked as a key in every
//! layer and left out of the masked mean, so it cannot change `F_a` (the candle path computes
//! and discards it). The working buffers are kept per thread across calls.
//!
//! # Shapes
//! [`Encoder::encode`]: agent rows (global `b·N + i`) of a [`View`] → `F_a` rows `[rows, d]`.

use super::attention::Attention;
use super::linear::{Dense, relu};
use super::norm::Norm;
use super::view::{View, host, run_means};
use crate::encoder::{AGENT_FEATURES, AgentEncoder};
use crate::error::Result;

/// One `torch.nn.TransformerEncoderLayer` (post-norm, ReLU).
#[derive(Debug, Clone)]
struct EncoderLayer {
    attn: Attention,
    linear1: Dense,
    linear2: Dense,
    norm1: Norm,
    norm2: Norm,
}

/// The agent encoder, as [`AgentEncoder`].
#[derive(Debug, Clone)]
pub(super) struct Encoder {
    input_proj: Dense,
    pos: Vec<f32>,
    class: Vec<f32>,
    layers: Vec<EncoderLayer>,
}

impl Encoder {
    /// The weights of a candle [`AgentEncoder`].
    pub(super) fn new(encoder: &AgentEncoder) -> Result<Encoder> {
        Ok(Encoder {
            input_proj: Dense::from_linear(encoder.input_proj())?,
            pos: host(encoder.pos_embedding())?,
            class: host(encoder.class_embedding())?,
            layers: encoder
                .layers()
                .iter()
                .map(|layer| {
                    let (linear1, linear2) = layer.feed_forward();
                    let (norm1, norm2) = layer.norms();
                    Ok(EncoderLayer {
                        attn: Attention::new(layer.self_attn())?,
                        linear1: Dense::from_linear(linear1)?,
                        linear2: Dense::from_linear(linear2)?,
                        norm1: Norm::new(norm1)?,
                        norm2: Norm::new(norm2)?,
                    })
                })
                .collect::<Result<Vec<_>>>()?,
        })
    }

    /// `F_a` rows of the agent rows `rows` (global `b·N + i`), `[rows, d]`.
    pub(super) fn encode(&self, view: &View, rows: &[usize]) -> Vec<f32> {
        let (d, th, f) = (self.input_proj.out, view.th, AGENT_FEATURES);
        ENCODER_BUFFERS.with(|cell| {
            let mut guard = cell.borrow_mut();
            let EncoderBuffers {
                starts,
                x,
                steps,
                classes,
                h,
                qkv,
                merged,
                a,
                ff,
                ff2,
                scores,
            } = &mut *guard;
            // Observed tokens only, each agent's a contiguous run.
            starts.clear();
            x.clear();
            steps.clear();
            classes.clear();
            for &r in rows {
                starts.push(steps.len());
                for t in 0..th {
                    if view.mask[r * th + t] > 0.5 {
                        let step = &view.agents[(r * th + t) * f..(r * th + t + 1) * f];
                        x.extend_from_slice(step);
                        steps.push(t);
                        classes.push(view.class[r] as usize);
                    }
                }
            }
            starts.push(steps.len());
            let tokens = steps.len();
            self.input_proj.apply(x, tokens, h);
            for (tok, row) in h.chunks_exact_mut(d).enumerate() {
                let pos = &self.pos[steps[tok] * d..(steps[tok] + 1) * d];
                let class = &self.class[classes[tok] * d..(classes[tok] + 1) * d];
                for ((v, p), c) in row.iter_mut().zip(pos).zip(class) {
                    *v = (*v + p) + c;
                }
            }
            merged.clear();
            merged.resize(tokens * d, 0.0);
            for layer in &self.layers {
                layer.attn.qkv.apply(h, tokens, qkv);
                layer.attn.attend_runs(qkv, starts, merged, scores);
                layer.attn.out.apply(merged, tokens, a);
                for (v, x) in h.iter_mut().zip(a.iter()) {
                    *v += x;
                }
                layer.norm1.apply(h);
                layer.linear1.apply(h, tokens, ff);
                relu(ff);
                layer.linear2.apply(ff, tokens, ff2);
                for (v, x) in h.iter_mut().zip(ff2.iter()) {
                    *v += x;
                }
                layer.norm2.apply(h);
            }
            // Masked mean over the observed steps (zeros for an agent without one).
            run_means(h, starts, d)
        })
    }
}

/// The encoder's working buffers, kept per thread across calls (no allocation, no page
/// faults once warm).
#[derive(Default)]
struct EncoderBuffers {
    starts: Vec<usize>,
    x: Vec<f32>,
    steps: Vec<usize>,
    classes: Vec<usize>,
    h: Vec<f32>,
    qkv: Vec<f32>,
    merged: Vec<f32>,
    a: Vec<f32>,
    ff: Vec<f32>,
    ff2: Vec<f32>,
    scores: Vec<f32>,
}

thread_local! {
    static ENCODER_BUFFERS: std::cell::RefCell<EncoderBuffers> =
        std::cell::RefCell::new(EncoderBuffers::default());
}
