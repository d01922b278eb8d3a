//! The sharded loader of data-parallel training ([`Loader::shard`]): every sample exactly once
//! across ranks, the union of the ranks' step-`g` batches equal to one process's batch `g` of
//! `B·W` samples, equal batch counts with `drop_last`, and refusal of a bad rank.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_data::{Dataset, Loader, Result, Sample};
use proptest::prelude::*;

/// A dataset of `n` indices; only the loader's index arithmetic is under test.
#[derive(Debug)]
struct Indices(usize);

impl Dataset for Indices {
    fn len(&self) -> usize {
        self.0
    }
    fn get(&self, _i: usize) -> Result<Sample> {
        unreachable!("the sharding tests read batch indices only")
    }
}

fn shards(n: usize, bs: usize, w: usize, seed: u64, drop_last: bool) -> Vec<Vec<Vec<usize>>> {
    (0..w)
        .map(|r| {
            Loader::new(&Indices(n), bs)
                .unwrap()
                .shuffle(seed)
                .drop_last(drop_last)
                .shard(r, w)
                .unwrap()
                .batch_indices(3)
        })
        .collect()
}

proptest! {
    #[test]
    fn every_sample_exactly_once_across_ranks(n in 0usize..300, bs in 1usize..20, w in 1usize..6, seed: u64) {
        let ranks = shards(n, bs, w, seed, false);
        let mut all: Vec<usize> = ranks.iter().flatten().flatten().copied().collect();
        all.sort_unstable();
        prop_assert_eq!(all, (0..n).collect::<Vec<_>>());
        // Batch counts: the rank's own loader says the same; they differ by at most one.
        for (r, batches) in ranks.iter().enumerate() {
            let data = Indices(n);
            let loader = Loader::new(&data, bs).unwrap().shard(r, w).unwrap();
            prop_assert_eq!(loader.n_batches(), batches.len());
            prop_assert!(batches.iter().all(|b| !b.is_empty() && b.len() <= bs));
        }
        let counts: Vec<usize> = ranks.iter().map(Vec::len).collect();
        prop_assert!(counts.iter().max().unwrap() - counts.iter().min().unwrap() <= 1);
    }

    #[test]
    fn step_g_of_w_ranks_is_one_process_batch_g(n in 0usize..300, bs in 1usize..20, w in 1usize..6, seed: u64, drop_last: bool) {
        let ranks = shards(n, bs, w, seed, drop_last);
        let one = Loader::new(&Indices(n), bs * w)
            .unwrap()
            .shuffle(seed)
            .drop_last(drop_last)
            .batch_indices(3);
        for (g, global) in one.iter().enumerate() {
            // Concatenated in rank order, the ranks' batch g is the one-process batch g.
            let joined: Vec<usize> = ranks
                .iter()
                .filter_map(|r| r.get(g))
                .flatten()
                .copied()
                .collect();
            prop_assert_eq!(&joined, global);
        }
        if drop_last {
            for r in &ranks {
                prop_assert_eq!(r.len(), n / (bs * w));
                prop_assert!(r.iter().all(|b| b.len() == bs));
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_shards_and_another_epoch_another() {
    let a = shards(250, 8, 3, 11, false);
    assert_eq!(a, shards(250, 8, 3, 11, false));
    let loader = Loader::new(&Indices(250), 8).unwrap().shuffle(11);
    assert_ne!(loader.batch_indices(3), loader.batch_indices(4));
    // A worked case: 10 samples, batch 2, 3 ranks, in order: global batches of 6, then 4 left
    // split 2 / 1 / 1.
    let worked: Vec<Vec<Vec<usize>>> = (0..3)
        .map(|r| {
            Loader::new(&Indices(10), 2)
                .unwrap()
                .shard(r, 3)
                .unwrap()
                .batch_indices(0)
        })
        .collect();
    assert_eq!(
        worked,
        vec![
            vec![vec![0, 1], vec![6, 7]],
            vec![vec![2, 3], vec![8]],
            vec![vec![4, 5], vec![9]],
        ]
    );
}

#[test]
fn a_bad_rank_is_refused() {
    for (r, w) in [(0, 0), (2, 2), (5, 3)] {
        let err = Loader::new(&Indices(5), 2)
            .unwrap()
            .shard(r, w)
            .unwrap_err();
        assert!(err.to_string().contains("rank"), "{err}");
    }
}
