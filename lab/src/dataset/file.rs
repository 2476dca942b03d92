//! The dataset file: one versioned binary file (`dataset.lhgd`) and a JSON summary.
//!
//! Layout: magic `LHGDDATA` (8 bytes) · format version (u32 LE) · payload length
//! (u64 LE) · CRC-32 of the payload (u32 LE) · payload (bincode 2, standard
//! config, serde). The reader checks each in turn, so a wrong file, an old
//! version, a truncated copy and a corrupted one each get their own error.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::dataset::demos::{Demo, PairReport, Variant};
use crate::dataset::samples::{CloudOptions, Sample};

pub const MAGIC: [u8; 8] = *b"LHGDDATA";
/// Bump on any change of [`Dataset`]'s layout.
pub const FORMAT_VERSION: u32 = 3;
/// The file name `lhgd dataset` writes into its `--out` folder.
pub const DATASET_FILE: &str = "dataset.lhgd";
const HEADER_LEN: usize = 8 + 4 + 8 + 4;

/// Everything one `lhgd dataset` run produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    /// The paper's racks or the rack family's training racks.
    pub racks: crate::dataset::RackSet,
    pub variant: Variant,
    pub seed: u64,
    pub demos_per_pair: usize,
    pub samples_per_demo: usize,
    pub cloud: CloudOptions,
    pub demos: Vec<Demo>,
    pub samples: Vec<Sample>,
    pub reports: Vec<PairReport>,
}

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not an lhgd dataset (bad magic); make one with `lhgd dataset`")]
    BadMagic { path: PathBuf },
    #[error("{path}: dataset format {found}, this build reads {expected}; regenerate with `lhgd dataset`")]
    Version {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error("{path}: truncated: header promises {expected} payload bytes, file has {found}")]
    Truncated {
        path: PathBuf,
        expected: u64,
        found: u64,
    },
    #[error("{path}: payload checksum mismatch (file corrupted)")]
    Checksum { path: PathBuf },
    #[error("{path}: cannot decode payload: {message}")]
    Decode { path: PathBuf, message: String },
}

impl Dataset {
    /// Encode to the file layout.
    pub fn to_bytes(&self) -> Vec<u8> {
        let payload = bincode::serde::encode_to_vec(self, bincode::config::standard())
            .expect("dataset types serialise");
        let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        out
    }

    /// Decode the file layout; `path` only names the source in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Dataset, DatasetError> {
        let path = path.to_path_buf();
        if bytes.len() < 8 || bytes[..8] != MAGIC {
            return Err(DatasetError::BadMagic { path });
        }
        if bytes.len() < HEADER_LEN {
            return Err(DatasetError::Truncated {
                path,
                expected: HEADER_LEN as u64,
                found: bytes.len() as u64,
            });
        }
        let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().expect("4 bytes"));
        let version = u32_at(8);
        if version != FORMAT_VERSION {
            return Err(DatasetError::Version {
                path,
                found: version,
                expected: FORMAT_VERSION,
            });
        }
        let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
        let payload = &bytes[HEADER_LEN..];
        if (payload.len() as u64) < len {
            return Err(DatasetError::Truncated {
                path,
                expected: len,
                found: payload.len() as u64,
            });
        }
        let payload = &payload[..len as usize];
        if crc32fast::hash(payload) != u32_at(20) {
            return Err(DatasetError::Checksum { path });
        }
        let (d, _) =
            bincode::serde::decode_from_slice(payload, bincode::config::standard()).map_err(|e| {
                DatasetError::Decode {
                    path,
                    message: e.to_string(),
                }
            })?;
        Ok(d)
    }

    pub fn write(&self, path: &Path) -> Result<(), DatasetError> {
        std::fs::write(path, self.to_bytes()).map_err(|source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    pub fn read(path: &Path) -> Result<Dataset, DatasetError> {
        let bytes = std::fs::read(path).map_err(|source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Dataset::from_bytes(&bytes, path)
    }
}
