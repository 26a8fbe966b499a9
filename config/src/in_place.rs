//! A small record rewritten in place, for state written too often for
//! [`write_atomic`](crate::write_atomic)'s fsync and rename (every batch of
//! reports, every command sent): one positioned write of a fixed length at
//! the file's start, which a killed process cannot leave half done, with
//! the JSON padded by blanks. Without fsync it survives the death of the
//! process, not a power cut.

use std::fs::{File, OpenOptions};
use std::os::unix::fs::FileExt;
use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

/// Why a record could not be written.
#[derive(Debug, thiserror::Error)]
pub enum InPlaceError {
    /// The file could not be opened or written.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// The record is longer than the file's fixed length.
    #[error("a record of {len} bytes does not fit in {max}")]
    TooLong {
        /// The record's length.
        len: usize,
        /// The fixed length.
        max: usize,
    },
}

/// A file holding one record of at most `len` bytes.
#[derive(Debug)]
pub struct InPlace {
    file: File,
    len: usize,
}

impl InPlace {
    /// Opens (or creates) the record file at `path` for records of at most
    /// `len` bytes.
    pub fn open(path: &Path, len: usize) -> std::io::Result<Self> {
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(path)?;
        Ok(Self { file, len })
    }

    /// Replaces the record with `value`, in one write.
    pub fn write<T: Serialize>(&self, value: &T) -> Result<(), InPlaceError> {
        let mut buf = serde_json::to_vec(value).map_err(std::io::Error::other)?;
        if buf.len() > self.len {
            return Err(InPlaceError::TooLong {
                len: buf.len(),
                max: self.len,
            });
        }
        buf.resize(self.len, b' ');
        self.file.write_all_at(&buf, 0)?;
        Ok(())
    }

    /// The record in the file at `path`, if there is a whole one.
    pub fn read<T: DeserializeOwned>(path: &Path) -> Option<T> {
        serde_json::from_slice(&std::fs::read(path).ok()?).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shorter_record_replaces_a_longer_one_and_garbage_reads_as_none() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.json");
        let r = InPlace::open(&path, 64).unwrap();
        r.write(&vec![1u64, 2, 3, 4, 5, 6]).unwrap();
        r.write(&vec![7u64]).unwrap();
        assert_eq!(InPlace::read::<Vec<u64>>(&path), Some(vec![7]));
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 64);
        assert!(matches!(
            r.write(&"x".repeat(100)),
            Err(InPlaceError::TooLong { len: 102, max: 64 })
        ));
        assert_eq!(InPlace::read::<Vec<u64>>(&path), Some(vec![7]), "unchanged");
        std::fs::write(&path, b"{\"half").unwrap();
        assert_eq!(InPlace::read::<Vec<u64>>(&path), None);
        assert_eq!(InPlace::read::<Vec<u64>>(&dir.path().join("none")), None);
    }
}
