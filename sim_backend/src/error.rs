use std::path::PathBuf;

/// Why a scene could not be made, read or used. Every variant names the file or value at fault;
/// all are bad input for the command line.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A file could not be read or written.
    #[error("{}: {action}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done, such as "cannot read".
        action: &'static str,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A file is not in the format it claims.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the line or element where known.
        message: String,
    },
    /// A furniture model a home refers to is not on disk.
    #[error("{}: furniture model {model:?} not found (looked beside the file and in each parent directory)", home.display())]
    MissingModel {
        /// The home file.
        home: PathBuf,
        /// The model path as the home writes it.
        model: String,
    },
    /// A part of a scene over a fixed capacity, refused at load time.
    #[error("{}: {part} is over the capacity of {limit}", path.display())]
    Capacity {
        /// The file.
        path: PathBuf,
        /// The part at fault, such as `texture image "wood.jpg"`.
        part: String,
        /// The capacity exceeded.
        limit: String,
    },
    /// A scene without a single triangle.
    #[error("{}: the scene has no triangles", path.display())]
    NoTriangles {
        /// The file.
        path: PathBuf,
    },
    /// A scene where no floor is wide enough for the robot.
    #[error(
        "{scene}: no navigable floor: nowhere is the floor free for a robot of radius {radius_m} m"
    )]
    NoNavigableFloor {
        /// The scene's name.
        scene: String,
        /// The robot radius used.
        radius_m: f64,
    },
    /// A procedural seed outside the generator's range.
    #[error("seed {seed} is out of range: procedural seeds run from 0 to {max}")]
    SeedOutOfRange {
        /// The seed given.
        seed: u64,
        /// The largest seed.
        max: u64,
    },
}

impl SimError {
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        action: &'static str,
        source: std::io::Error,
    ) -> Self {
        Self::Io {
            path: path.into(),
            action,
            source,
        }
    }

    pub(crate) fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Format {
            path: path.into(),
            message: message.into(),
        }
    }
}
