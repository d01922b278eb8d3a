//! Seeded parameter initialisation: a [`VarBuilder`] backend that creates every variable of a
//! [`VarMap`] from a seed, with the same distributions candle's own initialisers use.
//!
//! Paper: none (reproducibility). candle's CPU device draws its random initial weights from an
//! unseeded thread-local generator (`Device::set_seed` is not supported on the CPU), so two
//! `VarMap`-built models differ run to run. [`SeededInit`] replaces that draw:
//!
//! - the variable named `name` (its full `vb.pp(..)` path) is drawn from a ChaCha8 stream
//!   seeded with `mix(seed) ⊕ FNV-1a(name)`: a parameter's initial value depends only on the seed,
//!   its name, shape and initialiser, **not on the order in which modules are built** (adding a
//!   module leaves every other parameter's initial value unchanged);
//! - the distributions are candle's [`Init`] variants, evaluated as candle does:
//!   `Const(c)`, `Uniform{lo, up}`, `Randn{mean, stdev}`, and Kaiming with
//!   `std = gain / sqrt(fan)` (`fan` from [`candle_nn::init::FanInOut::for_shape`]), uniform
//!   on `±sqrt(3)·std` or normal with that `std`;
//! - values are drawn in f64 and converted to the variable's dtype, on the CPU, then moved to
//!   the requested device: the same seed gives the same weights on every device and thread count.
//!
//! A variable already present in the map is returned as it is (shape checked), so building a
//! model over a loaded [`VarMap`] keeps the loaded values.
//!
//! # Shapes
//! Every variable has the shape its layer asks for (`Linear.weight [out, in]`, `bias [out]`).

use candle_core::{DType, Device, Shape, Tensor, Var};
use candle_nn::init::NormalOrUniform;
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{Init, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The seed stream of one named parameter: SplitMix64 of `seed`, XOR the 64-bit FNV-1a hash of
/// `name`.
pub fn parameter_seed(seed: u64, name: &str) -> u64 {
    let mut z = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    z ^ name.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// `n` values of the initialiser `init` for a variable of `shape`, from `rng` (f64).
fn draw(init: Init, shape: &Shape, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let n = shape.elem_count();
    let uniform = |rng: &mut ChaCha8Rng, lo: f64, up: f64| -> Vec<f64> {
        (0..n)
            .map(|_| lo + (up - lo) * rng.random::<f64>())
            .collect()
    };
    let normal = |rng: &mut ChaCha8Rng, mean: f64, stdev: f64| -> Vec<f64> {
        (0..n)
            .map(|_| {
                let z: f64 = StandardNormal.sample(rng);
                mean + stdev * z
            })
            .collect()
    };
    match init {
        Init::Const(c) => vec![c; n],
        Init::Uniform { lo, up } => uniform(rng, lo, up),
        Init::Randn { mean, stdev } => normal(rng, mean, stdev),
        Init::Kaiming {
            dist,
            fan,
            non_linearity,
        } => {
            let fan = fan.for_shape(shape).max(1);
            let std = non_linearity.gain() / (fan as f64).sqrt();
            match dist {
                NormalOrUniform::Uniform => {
                    let bound = 3f64.sqrt() * std;
                    uniform(rng, -bound, bound)
                }
                NormalOrUniform::Normal => normal(rng, 0.0, std),
            }
        }
    }
}

/// A [`SimpleBackend`] that fills a [`VarMap`] with seeded initial values (see the module docs).
#[derive(Clone)]
pub struct SeededInit {
    varmap: VarMap,
    seed: u64,
}

impl std::fmt::Debug for SeededInit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SeededInit")
            .field("seed", &self.seed)
            .finish_non_exhaustive()
    }
}

impl SeededInit {
    /// A backend that creates the missing variables of `varmap` from `seed`.
    pub fn new(varmap: &VarMap, seed: u64) -> Self {
        SeededInit {
            varmap: varmap.clone(),
            seed,
        }
    }

    /// The initial value of the parameter `name` (without touching any map).
    ///
    /// # Errors
    /// A candle error if the tensor cannot be created in `dtype` on `device`.
    pub fn initial_value(
        seed: u64,
        name: &str,
        shape: &Shape,
        init: Init,
        dtype: DType,
        device: &Device,
    ) -> candle_core::Result<Tensor> {
        let mut rng = ChaCha8Rng::seed_from_u64(parameter_seed(seed, name));
        let values = draw(init, shape, &mut rng);
        Tensor::from_vec(values, shape.clone(), &Device::Cpu)?
            .to_dtype(dtype)?
            .to_device(device)
    }
}

impl SimpleBackend for SeededInit {
    fn get(
        &self,
        s: Shape,
        name: &str,
        h: Init,
        dtype: DType,
        dev: &Device,
    ) -> candle_core::Result<Tensor> {
        let mut data = self
            .varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("the VarMap lock is poisoned".into()))?;
        if let Some(existing) = data.get(name) {
            let tensor = existing.as_tensor();
            if tensor.shape() != &s {
                return Err(candle_core::Error::UnexpectedShape {
                    msg: format!("shape mismatch for {name}"),
                    expected: s,
                    got: tensor.shape().clone(),
                });
            }
            return tensor.to_dtype(dtype);
        }
        let value = Self::initial_value(self.seed, name, &s, h, dtype, dev)?;
        let var = Var::from_tensor(&value)?;
        let tensor = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(tensor)
    }

    fn get_unchecked(
        &self,
        name: &str,
        dtype: DType,
        _dev: &Device,
    ) -> candle_core::Result<Tensor> {
        let data = self
            .varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("the VarMap lock is poisoned".into()))?;
        match data.get(name) {
            Some(var) => var.as_tensor().to_dtype(dtype),
            None => Err(candle_core::Error::CannotFindTensor {
                path: name.to_string(),
            }),
        }
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.varmap
            .data()
            .lock()
            .map(|d| d.contains_key(name))
            .unwrap_or(false)
    }
}

/// A [`VarBuilder`] that creates the variables of `varmap` from `seed` (see [`SeededInit`]).
pub fn seeded_var_builder(
    varmap: &VarMap,
    seed: u64,
    dtype: DType,
    device: &Device,
) -> VarBuilder<'static> {
    VarBuilder::from_backend(
        Box::new(SeededInit::new(varmap, seed)),
        dtype,
        device.clone(),
    )
}
