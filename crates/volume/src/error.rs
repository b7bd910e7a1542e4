use std::path::PathBuf;

/// Why a volume could not be loaded or built. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum VolumeError {
    /// The file could not be opened or read. (The OS error is part of the message, not
    /// a chained source, so error reports do not print it twice.)
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        error: std::io::Error,
    },
    /// The header is malformed or inconsistent.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The file ends before the voxel data does.
    #[error("{path}: truncated: expected {expected} bytes of voxel data, found {found}")]
    Truncated {
        /// The file holding the voxel data.
        path: PathBuf,
        /// Bytes the header promises.
        expected: u64,
        /// Bytes actually present.
        found: u64,
    },
    /// A well-formed file using a feature Brewster does not read.
    #[error("{path}: unsupported: {what}")]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// The feature.
        what: String,
    },
}

impl VolumeError {
    pub(crate) fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        VolumeError::Format {
            path: path.into(),
            message: message.into(),
        }
    }
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        VolumeError::Io {
            path: path.into(),
            error: source,
        }
    }
}
