//! The highD file format: column names of the three CSV files of one recording, exactly as the
//! dataset owners' format documentation (highD "Format and Conventions", also used by inD,
//! rounD and exiD for the shared columns) names them.
//!
//! A recording `NN` is three comma-separated files with a header row:
//! - `NN_recordingMeta.csv`: one row, [`RECORDING_META`];
//! - `NN_tracksMeta.csv`: one row per vehicle, [`TRACKS_META`];
//! - `NN_tracks.csv`: one row per vehicle and frame, [`TRACKS`].
//!
//! Conventions of the format (the adapter and the generator both follow them):
//! - frames are counted from 1 at `frameRate` = 25 Hz; positions in metres, velocities in m/s,
//!   accelerations in m/s²;
//! - the image coordinate frame: x to the right along the road, y *downwards* across it;
//! - `x, y` is the **upper-left corner** of the axis-aligned bounding box, `width` its extent
//!   along x (the vehicle length) and `height` its extent along y (the vehicle width);
//! - `drivingDirection` 1 = upper lanes, driving towards decreasing x (negative `xVelocity`);
//!   2 = lower lanes, driving towards increasing x;
//! - `upperLaneMarkings` / `lowerLaneMarkings` are `;`-separated y positions of the lane
//!   markings, top to bottom; `laneId` numbers the areas between consecutive markings from the
//!   top, starting at 2 for the first upper lane (1 is above the first upper marking), so with
//!   `u` upper and `l` lower markings the upper lanes are `2..=u` and the lower lanes
//!   `u + 2..=u + l`;
//! - neighbour ids (`precedingId`, ...) are 0 when there is no such vehicle; `dhw`, `thw`,
//!   `ttc` are 0 when undefined.

/// Columns of `NN_recordingMeta.csv`, in file order.
pub const RECORDING_META: [&str; 15] = [
    "id",
    "frameRate",
    "locationId",
    "speedLimit",
    "month",
    "weekDay",
    "startTime",
    "duration",
    "totalDrivenDistance",
    "totalDrivenTime",
    "numVehicles",
    "numCars",
    "numTrucks",
    "upperLaneMarkings",
    "lowerLaneMarkings",
];

/// Columns of `NN_tracksMeta.csv`, in file order.
pub const TRACKS_META: [&str; 16] = [
    "id",
    "width",
    "height",
    "initialFrame",
    "finalFrame",
    "numFrames",
    "class",
    "drivingDirection",
    "traveledDistance",
    "minXVelocity",
    "maxXVelocity",
    "meanXVelocity",
    "minDHW",
    "minTHW",
    "minTTC",
    "numLaneChanges",
];

/// Columns of `NN_tracks.csv`, in file order.
pub const TRACKS: [&str; 25] = [
    "frame",
    "id",
    "x",
    "y",
    "width",
    "height",
    "xVelocity",
    "yVelocity",
    "xAcceleration",
    "yAcceleration",
    "frontSightDistance",
    "backSightDistance",
    "dhw",
    "thw",
    "ttc",
    "precedingXVelocity",
    "precedingId",
    "followingId",
    "leftPrecedingId",
    "leftAlongsideId",
    "leftFollowingId",
    "rightPrecedingId",
    "rightAlongsideId",
    "rightFollowingId",
    "laneId",
];

/// The three file names of recording `id` (`01_recordingMeta.csv`, ...).
pub fn file_names(id: u32) -> [String; 3] {
    [
        format!("{id:02}_recordingMeta.csv"),
        format!("{id:02}_tracksMeta.csv"),
        format!("{id:02}_tracks.csv"),
    ]
}
