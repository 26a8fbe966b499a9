//! The access token: generated once from the operating system's random
//! number generator, kept in `DATA_DIR/web-token` (mode 0600) and reused on
//! later starts, so the owner's login link and scripts keep working.
//!
//! The token is a secret: its `Debug` form is redacted, and nothing in this
//! crate logs it. Comparisons run in constant time.

use std::fmt;
use std::fs;
use std::io::{self, Write};
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use rand::rngs::OsRng;
use rand::TryRngCore;

/// Name of the token file inside the data directory.
pub const TOKEN_FILE: &str = "web-token";

/// Random bytes in a token; its text is twice as many hex digits.
const TOKEN_BYTES: usize = 32;

/// Why the token could not be loaded or created.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    /// The data directory could not be created.
    #[error("cannot create the data directory {path}: {source}")]
    DataDir {
        /// The directory.
        path: PathBuf,
        /// What the operating system said.
        source: io::Error,
    },
    /// The operating system's random number generator failed.
    #[error("the operating system's random number generator failed: {0}")]
    Random(String),
    /// The token file could not be read, written or restricted to its owner.
    #[error("cannot use the token file {path}: {source}")]
    File {
        /// The token file (or its temporary sibling).
        path: PathBuf,
        /// What the operating system said.
        source: io::Error,
    },
}

/// The gateway's access token: 64 lower-case hex digits.
#[derive(Clone, PartialEq, Eq)]
pub struct Token(String);

impl Token {
    /// A fresh token from the operating system's random number generator.
    pub fn generate() -> Result<Self, TokenError> {
        let mut bytes = [0u8; TOKEN_BYTES];
        OsRng
            .try_fill_bytes(&mut bytes)
            .map_err(|e| TokenError::Random(e.to_string()))?;
        Ok(Self(bytes.iter().map(|b| format!("{b:02x}")).collect()))
    }

    /// The token's text, if `text` is a well-formed token (surrounding
    /// whitespace ignored).
    pub fn parse(text: &str) -> Option<Self> {
        let text = text.trim();
        let ok = text.len() == 2 * TOKEN_BYTES
            && text
                .bytes()
                .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
        ok.then(|| Self(text.to_owned()))
    }

    /// The token's text, for the login link and the `Authorization` header.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Whether `candidate` is this token; takes the same time wherever the
    /// first difference is.
    pub fn matches(&self, candidate: &str) -> bool {
        let (a, b) = (self.0.as_bytes(), candidate.as_bytes());
        if a.len() != b.len() {
            return false;
        }
        a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
    }

    /// The token kept in `data_dir`, or a new one stored there (mode 0600)
    /// when there is none or the file does not hold a well-formed token.
    ///
    /// Creation is atomic: the token is written to a private temporary file
    /// and hard-linked into place, so a crash never leaves a partial token
    /// and two gateways starting at once agree on one token.
    pub fn load_or_create(data_dir: &Path) -> Result<Self, TokenError> {
        fs::create_dir_all(data_dir).map_err(|source| TokenError::DataDir {
            path: data_dir.to_owned(),
            source,
        })?;
        let path = data_dir.join(TOKEN_FILE);
        let file_err = |path: &Path| {
            let path = path.to_owned();
            move |source| TokenError::File { path, source }
        };
        for _ in 0..3 {
            match fs::read_to_string(&path) {
                Ok(text) => {
                    if let Some(token) = Self::parse(&text) {
                        restrict_to_owner(&path).map_err(file_err(&path))?;
                        return Ok(token);
                    }
                    tracing::warn!(path = %path.display(), "token file is malformed; replacing it");
                    fs::remove_file(&path).map_err(file_err(&path))?;
                }
                Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                Err(e) => return Err(file_err(&path)(e)),
            }
            let token = Self::generate()?;
            if token.store_new(&path)? {
                tracing::info!(path = %path.display(), "created a new access token");
                return Ok(token);
            }
            // Another process created the file first: read its token.
        }
        Err(TokenError::File {
            path,
            source: io::Error::other("the token file keeps changing under us"),
        })
    }

    /// Writes the token to `path` unless that file exists; returns whether
    /// this token was stored.
    fn store_new(&self, path: &Path) -> Result<bool, TokenError> {
        let tmp = path.with_extension(format!("tmp-{}", std::process::id()));
        let file_err = |p: &Path| {
            let p = p.to_owned();
            move |source| TokenError::File { path: p, source }
        };
        let _ = fs::remove_file(&tmp);
        let mut file = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&tmp)
            .map_err(file_err(&tmp))?;
        let written = file
            .write_all(format!("{}\n", self.0).as_bytes())
            .and_then(|()| file.sync_all());
        drop(file);
        let linked = written.and_then(|()| fs::hard_link(&tmp, path));
        let _ = fs::remove_file(&tmp);
        match linked {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Ok(false),
            Err(e) => Err(file_err(path)(e)),
        }
    }
}

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Token(<redacted>)")
    }
}

/// Makes `path` readable and writable by its owner only.
fn restrict_to_owner(path: &Path) -> io::Result<()> {
    let mode = fs::metadata(path)?.permissions().mode() & 0o777;
    if mode != 0o600 {
        fs::set_permissions(path, fs::Permissions::from_mode(0o600))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_tokens_are_well_formed_and_distinct() {
        let a = Token::generate().unwrap();
        let b = Token::generate().unwrap();
        assert_eq!(a.as_str().len(), 64);
        assert!(Token::parse(a.as_str()).is_some());
        assert_ne!(a, b);
    }

    #[test]
    fn parse_rejects_malformed_text() {
        assert!(Token::parse("").is_none());
        assert!(Token::parse(&"g".repeat(64)).is_none());
        assert!(Token::parse(&"A".repeat(64)).is_none());
        assert!(Token::parse(&"a".repeat(63)).is_none());
        assert!(Token::parse(&format!(" {}\n", "a".repeat(64))).is_some());
    }

    #[test]
    fn matches_only_the_same_text() {
        let t = Token::parse(&"ab".repeat(32)).unwrap();
        assert!(t.matches(&"ab".repeat(32)));
        assert!(!t.matches(&"ab".repeat(31)));
        assert!(!t.matches(&format!("{}ac", "ab".repeat(31))));
        assert!(!t.matches(""));
    }

    #[test]
    fn debug_never_shows_the_token() {
        let t = Token::generate().unwrap();
        assert!(!format!("{t:?}").contains(t.as_str()));
    }

    #[test]
    fn malformed_file_is_replaced_and_permissions_are_fixed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(TOKEN_FILE);
        fs::write(&path, "not a token").unwrap();
        let t = Token::load_or_create(dir.path()).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap().trim(), t.as_str());
        fs::set_permissions(&path, fs::Permissions::from_mode(0o644)).unwrap();
        assert_eq!(Token::load_or_create(dir.path()).unwrap(), t);
        let mode = fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
    }
}
