//! Dataset splits. Splits are always by recording, scene or file, never by random window, so
//! no window of a test recording ever shares frames with a training window. The leak check of
//! two splits' samples is [`crate::sample::shared_samples`].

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
