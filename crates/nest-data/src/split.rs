//! Dataset splits. Splits are always by recording, scene or file, never by random window, so
//! no window of a test recording ever shares frames with a training window. The leak check of
//! two splits' samples is [`crate::sample::shared_samples`].
//!
//! [`Split`] is one of the three parts, and [`Split::ALL`] the three of them, for code that
//! iterates train / val / test (training, leak checks). What a task *reads* is a
//! [`Selection`]: one part, or [`Selection::All`], every recording, scene or file of the
//! source at once, for a dataset used only as a test set (CommonRoad, a transfer of a model
//! to real highway data). `All` is a separate type, not a fourth [`Split`], so that no sample
//! is ever labelled "all" and no code that matches on the three parts has to know of it: the
//! scenes and samples of an `All` selection carry [`Split::Test`].

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};

/// Train, validation or test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Training data.
    Train,
    /// Validation data (model selection).
    Val,
    /// Held-out test data.
    Test,
}

impl Split {
    /// All splits.
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// The lower-case name (`"train"`, `"val"`, `"test"`).
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Split {
    type Err = DataError;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "train" => Ok(Split::Train),
            "val" | "validation" => Ok(Split::Val),
            "test" => Ok(Split::Test),
            other => Err(DataError::InvalidConfig {
                what: "split",
                field: "split",
                reason: format!("unknown split {other:?} (expected train, val or test)"),
            }),
        }
    }
}

/// What a task reads: one part of the dataset's split, or every recording / scene / file of
/// it (see the [module docs](self)). Parsed from `train`, `val`, `test` or `all`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// One part.
    Split(Split),
    /// Every recording, scene or file, read as test data.
    All,
}

impl Selection {
    /// `"train"`, `"val"`, `"test"` or `"all"`.
    pub fn name(self) -> &'static str {
        match self {
            Selection::Split(s) => s.name(),
            Selection::All => "all",
        }
    }

    /// The part, `None` for [`Selection::All`].
    pub fn split(self) -> Option<Split> {
        match self {
            Selection::Split(s) => Some(s),
            Selection::All => None,
        }
    }

    /// The split the scenes and samples of this selection carry ([`Split::Test`] for
    /// [`Selection::All`]).
    pub fn label(self) -> Split {
        self.split().unwrap_or(Split::Test)
    }
}

impl From<Split> for Selection {
    fn from(s: Split) -> Self {
        Selection::Split(s)
    }
}

impl std::fmt::Display for Selection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Selection {
    type Err = DataError;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "all" => Ok(Selection::All),
            other => {
                other
                    .parse::<Split>()
                    .map(Selection::Split)
                    .map_err(|_| DataError::InvalidConfig {
                        what: "split",
                        field: "split",
                        reason: format!(
                            "unknown split {other:?} (expected train, val, test or all)"
                        ),
                    })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selections_parse_and_print_by_name() {
        for (text, sel) in [
            ("train", Selection::Split(Split::Train)),
            ("val", Selection::Split(Split::Val)),
            ("validation", Selection::Split(Split::Val)),
            ("test", Selection::Split(Split::Test)),
            ("all", Selection::All),
        ] {
            assert_eq!(text.parse::<Selection>().ok(), Some(sel), "{text}");
        }
        assert_eq!(Selection::All.to_string(), "all");
        assert_eq!(Selection::from(Split::Val).to_string(), "val");
        assert_eq!(Selection::All.label(), Split::Test);
        assert_eq!(Selection::All.split(), None);
        assert!("every".parse::<Selection>().is_err());
        // "all" is no Split: code iterating the three parts never sees it.
        assert!("all".parse::<Split>().is_err());
    }
}
