//! Atomic file writes: the one way every crate replaces a file, so that a
//! process killed at any instruction leaves either the old or the new
//! content, never a mixture or an empty file.

use std::path::Path;

/// Writes `bytes` to `path` so that a crash leaves either the old or the
/// new content: write a temporary file of its own (a fresh name in the same
/// folder, so two writes at once, or two files of one stem such as
/// `NAME.yaml` and `NAME.png`, never share it), fsync it, rename it over
/// `path`, fsync the folder. The file gets the permissions
/// `std::fs::File::create` would give it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::PermissionsExt;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(path.file_name().unwrap_or_default());
    prefix.push(".");
    let mut tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".tmp")
        .permissions(std::fs::Permissions::from_mode(0o666))
        .tempfile_in(dir)?;
    tmp.write_all(bytes)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_writes_of_files_with_one_stem_do_not_share_a_temporary() {
        let dir = tempfile::tempdir().unwrap();
        // Two writers in one process, as a map's YAML and PNG writers, or
        // the web gateway's PNG and JSON writers, are: each file must only
        // ever hold its own bytes.
        let writer = |name: &'static str, byte: u8| {
            let path = dir.path().join(name);
            std::thread::spawn(move || -> Result<(), String> {
                let bytes = vec![byte; 64 * 1024];
                for i in 0..300 {
                    write_atomic(&path, &bytes).map_err(|e| format!("{name} #{i}: {e}"))?;
                    let back = std::fs::read(&path).map_err(|e| format!("{name} #{i}: {e}"))?;
                    if back != bytes {
                        return Err(format!("{name} #{i} holds other bytes"));
                    }
                }
                Ok(())
            })
        };
        let (yaml, png) = (writer("a.yaml", b'y'), writer("a.png", b'p'));
        let results = [yaml.join().unwrap(), png.join().unwrap()];
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort_unstable();
        assert_eq!(results, [Ok(()), Ok(())]);
        assert_eq!(left, ["a.png", "a.yaml"]);
    }

    #[test]
    fn atomic_write_replaces_the_content_and_needs_the_folder() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state.json");
        write_atomic(&path, b"old, and longer").unwrap();
        write_atomic(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        assert!(write_atomic(&dir.path().join("missing").join("x.json"), b"x").is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn atomic_write_keeps_the_permissions_of_a_created_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let created = dir.path().join("created");
        std::fs::File::create(&created).unwrap();
        let written = dir.path().join("written");
        write_atomic(&written, b"x").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&written), mode(&created));
    }
}
