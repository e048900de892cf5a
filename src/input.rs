//! Reading the runner's input files with a size limit per kind of file: every scene, mesh,
//! motion and rig file a run opens goes through [`read_text`], so a path that names a device or
//! a huge file of junk is refused up front instead of filling the memory, and its error names
//! the file, the kind and the limit. [`clip`] keeps a quote of the input in an error message to
//! one short line.

use std::borrow::Cow;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The kinds of input file and their size limits (docs/limits.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputKind {
    /// A scene (RON): 4 MiB.
    Scene,
    /// A triangle mesh (OBJ): 512 MiB.
    Mesh,
    /// A keyframe motion file (RON): 64 MiB.
    Keyframes,
    /// A BVH motion capture file: [`snug_rig::bvh::MAX_BVH_BYTES`] (256 MiB).
    Bvh,
    /// A rig file (JSON): [`snug_rig::skeleton::MAX_RIG_BYTES`] (64 MiB).
    Rig,
}

impl InputKind {
    /// The largest file of this kind that is read, bytes.
    #[must_use]
    pub fn limit(self) -> u64 {
        match self {
            Self::Scene => 4 << 20,
            Self::Mesh => 512 << 20,
            Self::Keyframes => 64 << 20,
            Self::Bvh => snug_rig::bvh::MAX_BVH_BYTES,
            Self::Rig => snug_rig::skeleton::MAX_RIG_BYTES,
        }
    }

    /// What the file is, for messages.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Scene => "scene file",
            Self::Mesh => "OBJ mesh",
            Self::Keyframes => "motion file",
            Self::Bvh => "BVH motion file",
            Self::Rig => "rig file",
        }
    }
}

/// Why an input file was not read.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// The file could not be opened or read.
    #[error("cannot read {kind} {path}: {reason}")]
    Io {
        /// What the file should be.
        kind: &'static str,
        /// The file.
        path: PathBuf,
        /// The operating system's error (in the message, not a `source`: anyhow would print it twice).
        reason: std::io::Error,
    },
    /// The path names a device (`/dev/zero`, `/dev/urandom`, a terminal), not a file.
    #[error("{kind} {path} is a device, not a file (a {kind} is read up to {limit_mib} MiB)")]
    Device {
        /// What the file should be.
        kind: &'static str,
        /// The file.
        path: PathBuf,
        /// The limit of this kind, MiB.
        limit_mib: u64,
    },
    /// The file is larger than the limit of its kind.
    #[error(
        "{kind} {path} is larger than the {limit_mib} MiB a {kind} may have; is it the right file?"
    )]
    TooLarge {
        /// What the file should be.
        kind: &'static str,
        /// The file.
        path: PathBuf,
        /// The limit of this kind, MiB.
        limit_mib: u64,
    },
    /// The file is not UTF-8 text.
    #[error(
        "{kind} {path} is not UTF-8 text (line {line} has a byte that is not); is it the right file?"
    )]
    NotText {
        /// What the file should be.
        kind: &'static str,
        /// The file.
        path: PathBuf,
        /// The first line (1-based) with invalid UTF-8.
        line: usize,
    },
}

/// Reads the text file `path` of kind `kind`: refuses devices and files over the kind's
/// [`InputKind::limit`], and drops a UTF-8 byte-order mark at its start.
///
/// # Errors
/// An [`InputError`] naming the file, its kind and (when it is too large or a device) the limit.
pub fn read_text(path: &Path, kind: InputKind) -> Result<String, InputError> {
    read_text_limited(path, kind, kind.limit())
}

/// [`read_text`] with the limit `limit`, bytes.
fn read_text_limited(path: &Path, kind: InputKind, limit: u64) -> Result<String, InputError> {
    let io = |reason| InputError::Io {
        kind: kind.name(),
        path: path.to_path_buf(),
        reason,
    };
    let too_large = || InputError::TooLarge {
        kind: kind.name(),
        path: path.to_path_buf(),
        limit_mib: limit >> 20,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if is_device(&meta) {
        return Err(InputError::Device {
            kind: kind.name(),
            path: path.to_path_buf(),
            limit_mib: limit >> 20,
        });
    }
    if meta.is_file() && meta.len() > limit {
        return Err(too_large());
    }
    // a pipe or a file that grows while read: the limit holds all the same
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(too_large());
    }
    let mut text = String::from_utf8(bytes).map_err(|e| {
        let good = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        InputError::NotText {
            kind: kind.name(),
            path: path.to_path_buf(),
            line: 1 + good.iter().filter(|&&b| b == b'\n').count(),
        }
    })?;
    if text.starts_with('\u{feff}') {
        text.drain(..'\u{feff}'.len_utf8());
    }
    Ok(text)
}

/// Reads and parses an OBJ mesh ([`snug_numerics::mesh::parse_obj`]) within the
/// [`InputKind::Mesh`] limit.
///
/// # Errors
/// The file cannot be read (see [`read_text`]) or is not a triangle mesh.
pub fn read_mesh(path: &Path) -> anyhow::Result<snug_numerics::mesh::TriMesh> {
    let text = read_text(path, InputKind::Mesh)?;
    Ok(snug_numerics::mesh::parse_obj(&text, path)?)
}

#[cfg(unix)]
fn is_device(meta: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    t.is_char_device() || t.is_block_device()
}

#[cfg(not(unix))]
fn is_device(_meta: &std::fs::Metadata) -> bool {
    false
}

/// The longest quote of an input in an error message, characters.
pub const MAX_QUOTE_CHARS: usize = 200;

/// `message` cut to its first line and at most [`MAX_QUOTE_CHARS`] characters (with `…` where
/// it was cut): a parser's message may quote the input, and the input may be one endless line.
#[must_use]
pub fn clip(message: &str) -> Cow<'_, str> {
    let line = message.lines().next().unwrap_or("");
    match line.char_indices().nth(MAX_QUOTE_CHARS) {
        Some((at, _)) => Cow::Owned(format!("{}…", &line[..at])),
        None if line.len() < message.len() => Cow::Owned(format!("{line} …")),
        None => Cow::Borrowed(message),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str, bytes: &[u8]) -> PathBuf {
        let p = std::env::temp_dir().join(format!("snug-input-{}-{name}", std::process::id()));
        std::fs::write(&p, bytes).expect("write a temporary file");
        p
    }

    #[test]
    fn a_byte_order_mark_is_dropped() {
        let p = tmp("bom", "\u{feff}Scene()".as_bytes());
        assert_eq!(
            read_text(&p, InputKind::Scene).ok().as_deref(),
            Some("Scene()")
        );
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn files_over_the_limit_are_refused_with_file_kind_and_limit() {
        let p = tmp("big", &vec![b'v'; (2 << 20) + 1]);
        let e = read_text_limited(&p, InputKind::Mesh, 2 << 20).map(|_| ());
        let msg = format!("{}", e.expect_err("over the limit"));
        assert!(msg.contains("OBJ mesh") && msg.contains("2 MiB"), "{msg}");
        assert!(msg.contains(&p.display().to_string()), "{msg}");
        assert!(read_text_limited(&p, InputKind::Mesh, 3 << 20).is_ok());
        let _ = std::fs::remove_file(p);
    }

    #[cfg(unix)]
    #[test]
    fn devices_are_refused() {
        let e = read_text(Path::new("/dev/zero"), InputKind::Mesh).map(|_| ());
        let msg = format!("{}", e.expect_err("a device"));
        assert!(
            msg.contains("/dev/zero") && msg.contains("512 MiB"),
            "{msg}"
        );
    }

    #[test]
    fn invalid_utf8_names_the_line() {
        let p = tmp("latin1", b"v 0 0 0\nv 1 0 0 \xe9\n");
        let msg = format!("{}", read_text(&p, InputKind::Mesh).expect_err("not text"));
        assert!(msg.contains("line 2"), "{msg}");
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn clip_keeps_one_short_line() {
        assert_eq!(clip("short"), "short");
        let long = "x".repeat(5000);
        assert_eq!(clip(&long).chars().count(), MAX_QUOTE_CHARS + 1);
        assert_eq!(clip("one\ntwo"), "one …");
    }
}
