//! The `Dataset` trait and a seeded, parallel batch loader.

use candle_core::Device;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::batch::Batch;
use crate::error::{DataError, Result, out_of_range};
use crate::sample::Sample;

/// A random-access collection of samples.
pub trait Dataset: Sync {
    /// Number of samples.
    fn len(&self) -> usize;

    /// Whether there is no sample.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Builds sample `i`.
    ///
    /// # Errors
    /// Whatever building the sample can fail with; an index `>= len()` is
    /// [`DataError::InvalidConfig`].
    fn get(&self, i: usize) -> Result<Sample>;
}

impl Dataset for Vec<Sample> {
    fn len(&self) -> usize {
        self.as_slice().len()
    }

    fn get(&self, i: usize) -> Result<Sample> {
        self.as_slice()
            .get(i)
            .cloned()
            .ok_or_else(|| out_of_range(i, self.as_slice().len()))
    }
}

/// Builds every sample of a dataset in parallel, in index order.
///
/// # Errors
/// The first error of any sample (by index).
pub fn build_all<D: Dataset + ?Sized>(dataset: &D) -> Result<Vec<Sample>> {
    (0..dataset.len())
        .into_par_iter()
        .map(|i| dataset.get(i))
        .collect()
}

/// Batches a dataset: optionally shuffled with a seed (a fresh permutation per epoch, a pure
/// function of `(seed, epoch)`), samples of a batch built in parallel with rayon.
///
/// # Sharding
/// With [`Loader::shard`]`(rank, world_size)` (data-parallel training, `W = world_size`
/// processes) every rank computes the same order; the global batch `g` is
/// `order[g·B·W .. (g+1)·B·W]` and rank `r` takes its `r`-th slice of `B` samples, so the
/// union of the ranks' batches at step `g` is the batch of one process with batch size
/// `B·W`. A last partial global batch of `m` samples is split into `W` contiguous parts of
/// `⌊m/W⌋` or `⌈m/W⌉` samples (the first `m mod W` ranks one more); a rank whose part is
/// empty has one batch fewer. With `drop_last` that global batch is dropped, and every rank
/// has `⌊n / (B·W)⌋` batches. Without `drop_last` every sample is in exactly one rank's
/// batches.
#[derive(Debug, Clone)]
pub struct Loader<'a, D: Dataset + ?Sized> {
    dataset: &'a D,
    batch_size: usize,
    shuffle: Option<u64>,
    drop_last: bool,
    rank: usize,
    world_size: usize,
    device: Device,
}

impl<'a, D: Dataset + ?Sized> Loader<'a, D> {
    /// A loader over `dataset` with batches of `batch_size` on the CPU, in order.
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for a zero batch size.
    pub fn new(dataset: &'a D, batch_size: usize) -> Result<Self> {
        if batch_size == 0 {
            return Err(DataError::InvalidConfig {
                what: "loader",
                field: "batch_size",
                reason: "must be at least 1".into(),
            });
        }
        Ok(Loader {
            dataset,
            batch_size,
            shuffle: None,
            drop_last: false,
            rank: 0,
            world_size: 1,
            device: Device::Cpu,
        })
    }

    /// This process's shard of `world_size` (see the [type docs](Loader)).
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for `world_size = 0` or `rank >= world_size`.
    pub fn shard(mut self, rank: usize, world_size: usize) -> Result<Self> {
        if world_size == 0 || rank >= world_size {
            return Err(DataError::InvalidConfig {
                what: "loader",
                field: "rank",
                reason: format!(
                    "rank {rank} of world size {world_size}: needs world_size >= 1 and rank < world_size"
                ),
            });
        }
        self.rank = rank;
        self.world_size = world_size;
        Ok(self)
    }

    /// Shuffles with `seed` (a different permutation every epoch).
    pub fn shuffle(mut self, seed: u64) -> Self {
        self.shuffle = Some(seed);
        self
    }

    /// Drops the last incomplete batch.
    pub fn drop_last(mut self, drop_last: bool) -> Self {
        self.drop_last = drop_last;
        self
    }

    /// Puts the batches on `device`.
    pub fn device(mut self, device: Device) -> Self {
        self.device = device;
        self
    }

    /// The sample order of `epoch`.
    pub fn order(&self, epoch: u64) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.dataset.len()).collect();
        if let Some(seed) = self.shuffle {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(epoch);
            order.shuffle(&mut rng);
        }
        order
    }

    /// Number of batches per epoch (of this rank).
    pub fn n_batches(&self) -> usize {
        let n = self.dataset.len();
        let global = self.batch_size * self.world_size;
        let full = n / global;
        let rest = n % global;
        if self.drop_last || rest == 0 {
            full
        } else {
            full + usize::from(self.partial_part(rest).1 > 0)
        }
    }

    /// The `(offset, length)` of this rank's part of a last global batch of `m` samples.
    fn partial_part(&self, m: usize) -> (usize, usize) {
        let (w, r) = (self.world_size, self.rank);
        let (base, extra) = (m / w, m % w);
        (r * base + r.min(extra), base + usize::from(r < extra))
    }

    /// The sample indices of each of this rank's batches of `epoch`, in order.
    pub fn batch_indices(&self, epoch: u64) -> Vec<Vec<usize>> {
        let order = self.order(epoch);
        let (bs, w) = (self.batch_size, self.world_size);
        let global = bs * w;
        let full = order.len() / global;
        let mut out: Vec<Vec<usize>> = (0..full)
            .map(|g| {
                let start = g * global + self.rank * bs;
                order[start..start + bs].to_vec()
            })
            .collect();
        let rest = order.len() - full * global;
        if !self.drop_last && rest > 0 {
            let (offset, len) = self.partial_part(rest);
            if len > 0 {
                let start = full * global + offset;
                out.push(order[start..start + len].to_vec());
            }
        }
        out
    }

    /// The batches of `epoch`, built lazily.
    pub fn epoch(&self, epoch: u64) -> impl Iterator<Item = Result<Batch>> + '_ {
        self.batch_indices(epoch).into_iter().map(move |idx| {
            let samples: Vec<Sample> = idx
                .par_iter()
                .map(|&i| self.dataset.get(i))
                .collect::<Result<_>>()?;
            Batch::collate(&samples, &self.device)
        })
    }
}
