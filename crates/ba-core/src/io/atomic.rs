//! Atomic file replacement: a reader sees either the old file or the complete new one, never a
//! partial write.
//!
//! [`write_atomic`] is one destination committed through [`super::commit::Outputs`]: the
//! bytes go to a fresh temporary file in the destination's directory (so the final rename
//! stays within one file system), which is flushed to disk (`fsync`) and then renamed over the
//! destination. On any failure the temporary file is removed and the destination is untouched.
//! The rules of `Outputs` apply: symbolic links are followed (the target is replaced, the link
//! kept), folders, FIFOs and devices are refused. On Unix the directory is also synced so that
//! the rename itself survives a crash. A job with several outputs uses `Outputs` directly, so
//! that none is written unless all can be.

use std::path::Path;

use super::commit::Outputs;
use crate::Result;

/// Writes `bytes` to `path` atomically (temporary file, `fsync`, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut outputs = Outputs::new();
    let slot = outputs.declare("output", path)?;
    outputs.stage(slot, bytes)?;
    outputs.commit()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Error;
    use std::fs;

    fn names_in(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn writes_and_replaces_without_leftovers() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.json");
        write_atomic(&path, b"first").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"first");
        write_atomic(&path, b"second, longer").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second, longer");
        assert_eq!(names_in(dir.path()), vec!["out.json".to_owned()]);
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("target");
        // A directory in the way is refused before anything is written.
        fs::create_dir(&path).unwrap();
        fs::write(path.join("keep"), b"x").unwrap();
        let err = write_atomic(&path, b"data").unwrap_err();
        assert!(matches!(err, Error::InvalidArgument { .. }), "{err:?}");
        assert_eq!(names_in(dir.path()), vec!["target".to_owned()]);
        assert_eq!(fs::read(path.join("keep")).unwrap(), b"x");
    }

    #[test]
    fn a_missing_directory_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("no/such/dir/out.json");
        let err = write_atomic(&path, b"x").unwrap_err();
        assert!(matches!(err, Error::InvalidArgument { .. }), "{err:?}");
        assert!(err.to_string().contains("does not exist"), "{err}");
    }
}
