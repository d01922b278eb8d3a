//! The target windows of the highD, NGSIM and Argoverse 2 adapters: indexed scenes and
//! `(scene, track, current frame)` entries, and the rule that picks the current frames of a
//! track.
//!
//! A window is the frames `c + (k − (T_h − 1))·step`, `k = 0..T_h + T_f`, around a current
//! frame `c`, with `step` recording frames between two steps of the spec; [`Windows::get`] turns
//! an entry into its window and builds the sample with [`SceneIndex::build`].

use crate::error::{Result, out_of_range};
use crate::sample::{Sample, SceneIndex};
use crate::scene::Scene;
use crate::spec::SampleSpec;
use crate::track::Track;

/// The samples of an adapter: indexed scenes and the targets `(scene, track, current frame)`,
/// with `step` frames between consecutive steps of the spec.
#[derive(Debug, Clone)]
pub(crate) struct Windows {
    pub(crate) scenes: Vec<SceneIndex>,
    pub(crate) entries: Vec<(usize, usize, i64)>,
    pub(crate) step: i64,
    pub(crate) spec: SampleSpec,
}

/// What [`Windows::push_tracks`] found in one scene.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct TrackCounts {
    /// Tracks kept (accepted by the filter).
    pub(crate) agents: usize,
    /// Kept tracks with annotations but without a single full window.
    pub(crate) too_short: usize,
}

impl Windows {
    /// No scene and no entry yet, `step` frames between two steps of `spec`.
    pub(crate) fn new(step: i64, spec: &SampleSpec) -> Self {
        Windows {
            scenes: Vec::new(),
            entries: Vec::new(),
            step,
            spec: spec.clone(),
        }
    }

    /// Adds `scene` and, for every track that `keep` accepts, an entry at each of its
    /// [`current_frames`] at `self.step` frames per step, current frames `every` frames apart.
    pub(crate) fn push_tracks(
        &mut self,
        scene: Scene,
        every: i64,
        keep: impl Fn(&Track) -> bool,
    ) -> TrackCounts {
        let si = self.scenes.len();
        let mut counts = TrackCounts::default();
        for (ti, track) in scene.tracks.iter().enumerate() {
            if !keep(track) {
                continue;
            }
            counts.agents += 1;
            if track.is_empty() {
                continue;
            }
            let before = self.entries.len();
            let frames = current_frames(track, self.spec.history, self.step, every);
            self.entries.extend(frames.map(|c| (si, ti, c)));
            if self.entries.len() == before {
                counts.too_short += 1;
            }
        }
        self.scenes.push(SceneIndex::new(scene));
        counts
    }

    /// Sample `i` (entry order).
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`](crate::DataError::InvalidConfig) for an index out of range;
    /// as [`SceneIndex::build`].
    pub(crate) fn get(&self, i: usize) -> Result<Sample> {
        let &(si, ti, c) = self
            .entries
            .get(i)
            .ok_or_else(|| out_of_range(i, self.entries.len()))?;
        let th = self.spec.history as i64;
        let frames: Vec<i64> = (0..th + self.spec.future as i64)
            .map(|k| c + (k - (th - 1)) * self.step)
            .collect();
        let scene = self
            .scenes
            .get(si)
            .ok_or_else(|| out_of_range(si, self.scenes.len()))?;
        scene.build(ti, &frames, &self.spec)
    }

    /// The scenes.
    pub(crate) fn scenes(&self) -> impl Iterator<Item = &Scene> {
        self.scenes.iter().map(|s| &s.scene)
    }
}

/// The current frames `c` of `track`, increasing, at `step` frames per step: annotated frames
/// from `first + (history − 1)·step` on (`first` the track's first frame), `every` frames
/// apart, whose `history` steps `c − k·step` (`k < history`) and next step `c + step` are all
/// annotated. Walks the annotations, so a sparse track costs its rows only.
///
/// `step` and `every` are at least 1.
pub(crate) fn current_frames(
    track: &Track,
    history: usize,
    step: i64,
    every: i64,
) -> impl Iterator<Item = i64> + '_ {
    let (first, last) = track.span().unwrap_or((0, 0));
    let start = first.saturating_add((history as i64 - 1) * step);
    track.frames.iter().copied().filter(move |&c| {
        c >= start
            && (c - start) % every == 0
            && c.saturating_add(step) <= last
            && (0..history as i64).all(|k| track.index_of(c - k * step).is_some())
            && track.index_of(c + step).is_some()
    })
}

/// Implements [`Dataset`](crate::dataset::Dataset) for an adapter type whose samples are its
/// `windows: Windows` field, in entry order.
macro_rules! dataset_of_windows {
    ($adapter:ty) => {
        impl $crate::dataset::Dataset for $adapter {
            fn len(&self) -> usize {
                self.windows.entries.len()
            }

            fn get(&self, i: usize) -> $crate::error::Result<$crate::sample::Sample> {
                self.windows.get(i)
            }
        }
    };
}
pub(crate) use dataset_of_windows;
