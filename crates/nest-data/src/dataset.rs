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
#[derive(Debug, Clone)]
pub struct Loader<'a, D: Dataset + ?Sized> {
    dataset: &'a D,
    batch_size: usize,
    shuffle: Option<u64>,
    drop_last: bool,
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
            device: Device::Cpu,
        })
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

    /// Number of batches per epoch.
    pub fn n_batches(&self) -> usize {
        let n = self.dataset.len();
        if self.drop_last {
            n / self.batch_size
        } else {
            n.div_ceil(self.batch_size)
        }
    }

    /// The batches of `epoch`, built lazily.
    pub fn epoch(&self, epoch: u64) -> impl Iterator<Item = Result<Batch>> + '_ {
        let order = self.order(epoch);
        let n_batches = self.n_batches();
        (0..n_batches).map(move |b| {
            let end = ((b + 1) * self.batch_size).min(order.len());
            let idx = &order[b * self.batch_size..end];
            let samples: Vec<Sample> = idx
                .par_iter()
                .map(|&i| self.dataset.get(i))
                .collect::<Result<_>>()?;
            Batch::collate(&samples, &self.device)
        })
    }
}
