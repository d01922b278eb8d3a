//! `--device` of `train`, `eval`, `bench` and `predict`: `cpu`, `cuda` (GPU 0) or `cuda:N`
//! (the GPU of ordinal `N`), and the model wrapper that moves nest-eval's CPU batches there.
//!
//! `cuda` needs a binary built with `--features cuda`; without it the name is refused before
//! any work, with the build to use. A CUDA binary links the NVIDIA driver's `libcuda.so.1`
//! (candle links cudarc's driver bindings), so it starts only where the driver is installed
//! (README, "Build").

use anyhow::{Context, bail};
use candle_core::Device;
use nest_data::Batch;
use nest_eval::{Mode, Predicted, Predictor};
use nest_model::NestModel;

/// A parsed `--device`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceName {
    /// `cpu`.
    Cpu,
    /// `cuda` (ordinal 0) or `cuda:N`.
    Cuda(usize),
}

impl DeviceName {
    /// `cpu`, `cuda` or `cuda:N`.
    pub fn parse(name: &str) -> anyhow::Result<Self> {
        match name {
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda(0)),
            other => match other.strip_prefix("cuda:") {
                Some(n) => n.parse().map(Self::Cuda).map_err(|_| {
                    anyhow::anyhow!("--device {other:?}: the GPU ordinal must be a number (cuda:0)")
                }),
                None => bail!("unknown device {other:?} (expected cpu, cuda or cuda:N)"),
            },
        }
    }

    /// The device; `cuda` only in a build with `--features cuda`.
    pub fn open(self) -> anyhow::Result<Device> {
        match self {
            Self::Cpu => Ok(Device::Cpu),
            Self::Cuda(n) => {
                if !cfg!(feature = "cuda") {
                    bail!(
                        "--device cuda needs a build with `--features cuda` \
                         (bash scripts/cuda-build.sh; README, \"Build\")"
                    );
                }
                Device::new_cuda(n).with_context(|| format!("opening CUDA device {n}"))
            }
        }
    }
}

/// The device named on the command line (`cpu`, `cuda`, `cuda:N`).
pub fn device(name: &str) -> anyhow::Result<Device> {
    DeviceName::parse(name)?.open()
}

/// The model on `device`: nest-eval collates batches on the CPU, so each batch is moved to
/// the model's device first (on the CPU the tensors are shared, not copied).
pub struct OnDevice<'a> {
    /// The model, its weights on `device`.
    pub model: &'a NestModel,
    /// Where the model runs.
    pub device: Device,
}

impl OnDevice<'_> {
    fn moved(&self, b: &Batch) -> candle_core::Result<Batch> {
        let d = &self.device;
        let opt = |t: &Option<candle_core::Tensor>| t.as_ref().map(|t| t.to_device(d)).transpose();
        Ok(Batch {
            agents: b.agents.to_device(d)?,
            agent_mask: b.agent_mask.to_device(d)?,
            agent_valid: b.agent_valid.to_device(d)?,
            agent_class: b.agent_class.to_device(d)?,
            lanes: opt(&b.lanes)?,
            lane_valid: opt(&b.lane_valid)?,
            future: b.future.to_device(d)?,
            future_mask: b.future_mask.to_device(d)?,
            ..b.clone()
        })
    }
}

impl Predictor for OnDevice<'_> {
    fn name(&self) -> String {
        self.model.name()
    }

    fn predict(&self, batch: &Batch) -> nest_eval::Result<Vec<Vec<Mode>>> {
        self.model.predict(&self.moved(batch)?)
    }

    fn predict_detailed(&self, batch: &Batch) -> nest_eval::Result<Vec<Predicted>> {
        self.model.predict_detailed(&self.moved(batch)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse() {
        assert_eq!(DeviceName::parse("cpu").unwrap(), DeviceName::Cpu);
        assert_eq!(DeviceName::parse("cuda").unwrap(), DeviceName::Cuda(0));
        assert_eq!(DeviceName::parse("cuda:3").unwrap(), DeviceName::Cuda(3));
        let err = |n: &str| DeviceName::parse(n).unwrap_err().to_string();
        assert!(
            err("gpu").contains("expected cpu, cuda or cuda:N"),
            "{}",
            err("gpu")
        );
        assert!(
            err("cuda:").contains("must be a number"),
            "{}",
            err("cuda:")
        );
        assert!(
            err("cuda:x").contains("must be a number"),
            "{}",
            err("cuda:x")
        );
        assert!(err("cuda:-1").contains("must be a number"));
        assert!(err("CPU").contains("unknown device"));
    }

    #[test]
    fn cpu_opens() {
        assert!(device("cpu").unwrap().is_cpu());
    }

    /// Without the feature every CUDA name is refused before any work, naming the build.
    #[cfg(not(feature = "cuda"))]
    #[test]
    fn cuda_is_refused_without_the_feature() {
        for name in ["cuda", "cuda:0", "cuda:1"] {
            let e = device(name).unwrap_err().to_string();
            assert!(e.contains("--features cuda"), "{name}: {e}");
        }
    }
}
