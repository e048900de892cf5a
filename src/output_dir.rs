//! The output folder of a run: the folder name a scene's `name` becomes ([`safe_name`]),
//! readying the folder ([`prepare`]: earlier outputs removed, no symlink followed), and the one
//! way every output file is written ([`write_atomic`]: a temporary file in the same folder,
//! renamed into place).
//!
//! Nothing is written outside the folder: the default folder `out/<name>` takes the scene name
//! through [`safe_name`], `frames` is a real folder (a symlink there is replaced), and the
//! rename of [`write_atomic`] replaces a symlink at an output's name instead of writing
//! through it.

use anyhow::{Context, Result, bail};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// The longest folder name [`safe_name`] gives, bytes.
pub const MAX_NAME_BYTES: usize = 100;

/// The folder name of a scene named `name`: every character other than `A`–`Z`, `a`–`z`,
/// `0`–`9`, `.`, `_` and `-` becomes `-` (so `/`, `\`, spaces, control characters and
/// non-ASCII letters do), leading dots become `-` (no hidden folder, never `.` or `..`), the
/// name is cut to [`MAX_NAME_BYTES`], and an empty name becomes `scene`.
#[must_use]
pub fn safe_name(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '-'
            }
        })
        .take(MAX_NAME_BYTES)
        .collect();
    let dots = s.len() - s.trim_start_matches('.').len();
    s.replace_range(..dots, &"-".repeat(dots));
    if s.is_empty() { "scene".into() } else { s }
}

/// The files a run writes into its folder (besides the snapshots of [`is_output_name`]).
pub const OUTPUT_FILES: &[&str] = &[
    "report.json",
    "tissue.vtu",
    "tissue_slice.png",
    "garment.png",
    "displacement.png",
    "pressure.png",
    "strain.png",
    "garment_rigid.obj",
    "garment_rigid.png",
    "garment_sink.png",
    "animation.glb",
    "index.html",
    crate::page::VIEWER_FILE,
    crate::compare::SURFACES_FILE,
];

/// Whether `name` is a file a run writes into its folder: one of [`OUTPUT_FILES`], a
/// `pictures_at` snapshot (`garment_t…png`, `pressure_t…png`, `displacement_t…png`) or a
/// temporary file of [`write_atomic`].
#[must_use]
pub fn is_output_name(name: &str) -> bool {
    OUTPUT_FILES.contains(&name)
        || (["garment_t", "pressure_t", "displacement_t"]
            .iter()
            .any(|p| name.starts_with(p))
            && name.ends_with(".png"))
        || is_temporary(name)
}

/// Whether `name` is a file a run writes into `plots/`.
fn is_plot_name(name: &str) -> bool {
    name.ends_with(".svg") || is_temporary(name)
}

/// Whether `name` is a file a run writes into `frames/`.
fn is_frame_name(name: &str) -> bool {
    (name.starts_with("skin_") || name.starts_with("garment_")) && name.ends_with(".obj")
        || is_temporary(name)
}

/// Whether `name` is a temporary file of [`write_atomic`].
fn is_temporary(name: &str) -> bool {
    name.starts_with('.') && name.contains(".tmp-")
}

/// Readies `o` for a run: creates it and its subfolders `frames` and `plots`, replaces a
/// symlink at either by a real folder, and removes the files an earlier run wrote there
/// ([`is_output_name`], the frames, the plots), so that the folder never shows an earlier
/// run's report or pictures as this one's. Other files are left alone.
///
/// # Errors
/// A folder that cannot be created or read, an output that cannot be removed, or `frames`
/// being a file.
pub fn prepare(o: &Path) -> Result<()> {
    std::fs::create_dir_all(o).with_context(|| format!("cannot create {}", o.display()))?;
    remove_matching(o, is_output_name)?;
    for (sub, what, matches) in [
        ("frames", "frames", is_frame_name as fn(&str) -> bool),
        ("plots", "plots", is_plot_name),
    ] {
        let dir = o.join(sub);
        match std::fs::symlink_metadata(&dir) {
            Ok(m) if m.file_type().is_symlink() => std::fs::remove_file(&dir)
                .with_context(|| format!("cannot replace the symlink {}", dir.display()))?,
            Ok(m) if !m.is_dir() => bail!(
                "{} is a file; the {what} go into a folder of that name",
                dir.display()
            ),
            _ => {}
        }
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        remove_matching(&dir, matches)?;
    }
    Ok(())
}

/// Removes the files (or symlinks) in `dir` whose name `matches`.
fn remove_matching(dir: &Path, matches: fn(&str) -> bool) -> Result<()> {
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))?;
    for e in entries {
        let e = e.with_context(|| format!("cannot read {}", dir.display()))?;
        let name = e.file_name();
        let is_file = e.file_type().is_ok_and(|t| !t.is_dir());
        if is_file && name.to_str().is_some_and(matches) {
            let p = e.path();
            std::fs::remove_file(&p)
                .with_context(|| format!("cannot remove {} of an earlier run", p.display()))?;
        }
    }
    Ok(())
}

/// Writes the file `path` with `write`: into a new temporary file beside it (`.NAME.tmp-PID`),
/// renamed to `path` once complete, so that `path` is either the earlier file or the whole new
/// one, never a part. A symlink at `path` is replaced, not written through. The temporary file
/// is removed when `write` fails.
///
/// # Errors
/// The temporary file cannot be created, written or renamed, or `write` fails.
pub fn write_atomic<E>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::result::Result<(), E>,
) -> Result<()>
where
    E: Into<anyhow::Error>,
{
    let tmp = temporary_name(path)?;
    let file = match File::create_new(&tmp) {
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            // left by a killed run of this process id: never ours to write through
            std::fs::remove_file(&tmp)
                .with_context(|| format!("cannot remove {}", tmp.display()))?;
            File::create_new(&tmp)
        }
        r => r,
    }
    .with_context(|| format!("cannot create {}", tmp.display()))?;
    let mut w = BufWriter::new(file);
    let written = write(&mut w)
        .map_err(Into::into)
        .and_then(|()| w.flush().map_err(anyhow::Error::from))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(anyhow::Error::from));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.with_context(|| format!("cannot write {}", path.display()))
}

/// `path`'s temporary name for [`write_atomic`].
fn temporary_name(path: &Path) -> Result<PathBuf> {
    let Some(name) = path.file_name() else {
        bail!("cannot write {}: not a file name", path.display());
    };
    let mut tmp = std::ffi::OsString::from(".");
    tmp.push(name);
    tmp.push(format!(".tmp-{}", std::process::id()));
    Ok(path.with_file_name(tmp))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("snug-outdir-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn hostile_names_become_one_plain_folder_name() {
        for (name, want) in [
            ("bracelet", "bracelet"),
            ("../../etc", "---..-etc"),
            ("/tmp/x", "-tmp-x"),
            (".", "-"),
            ("..", "--"),
            ("", "scene"),
            ("a\0b\nc", "a-b-c"),
            ("Röck skirt", "R-ck-skirt"),
            ("C:\\Windows", "C--Windows"),
        ] {
            assert_eq!(safe_name(name), want, "{name:?}");
        }
        let long = safe_name(&"é".repeat(500));
        assert_eq!(long.len(), MAX_NAME_BYTES);
        for name in ["..", "../x", "/abs", "a/../../b", "\u{7f}", "."] {
            let s = safe_name(name);
            let p = Path::new(&s);
            assert_eq!(p.components().count(), 1, "{name:?} -> {s:?}");
            assert!(
                matches!(p.components().next(), Some(std::path::Component::Normal(_))),
                "{name:?} -> {s:?}"
            );
        }
    }

    #[test]
    fn atomic_writes_leave_no_part_and_no_temporary() {
        let d = tmp("atomic");
        std::fs::create_dir_all(&d).expect("tmp dir");
        let p = d.join("report.json");
        write_atomic(&p, |w| w.write_all(b"first")).expect("write");
        let failed = write_atomic(&p, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read(&p).ok().as_deref(), Some(&b"first"[..]));
        let names: Vec<_> = std::fs::read_dir(&d)
            .expect("list")
            .filter_map(|e| e.ok())
            .map(|e| e.file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("report.json")]);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[cfg(unix)]
    #[test]
    fn symlinks_in_the_folder_are_replaced_not_followed() {
        let d = tmp("links");
        let outside = tmp("links-outside");
        std::fs::create_dir_all(&d).expect("tmp dir");
        std::fs::create_dir_all(&outside).expect("tmp dir");
        let target = outside.join("victim.txt");
        std::fs::write(&target, "keep").expect("victim");
        std::os::unix::fs::symlink(&target, d.join("tissue.vtu")).expect("link");
        std::os::unix::fs::symlink(&outside, d.join("frames")).expect("link");
        std::fs::write(outside.join("skin_00000.obj"), "keep").expect("victim");
        prepare(&d).expect("prepare");
        assert!(d.join("frames").is_dir() && !d.join("frames").is_symlink());
        std::os::unix::fs::symlink(&target, d.join("report.json")).expect("link");
        write_atomic(&d.join("report.json"), |w| w.write_all(b"{}")).expect("write");
        assert!(!d.join("report.json").is_symlink());
        assert_eq!(
            std::fs::read_to_string(&target).ok().as_deref(),
            Some("keep")
        );
        assert!(outside.join("skin_00000.obj").exists());
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::remove_dir_all(&outside);
    }

    #[test]
    fn prepare_removes_an_earlier_runs_outputs_only() {
        let d = tmp("stale");
        std::fs::create_dir_all(d.join("frames")).expect("tmp dir");
        for f in [
            "report.json",
            "garment_t0.50.png",
            "notes.txt",
            "frames/skin_00015.obj",
        ] {
            std::fs::write(d.join(f), "old").expect("old output");
        }
        prepare(&d).expect("prepare");
        assert!(d.join("notes.txt").exists());
        for f in ["report.json", "garment_t0.50.png", "frames/skin_00015.obj"] {
            assert!(!d.join(f).exists(), "{f}");
        }
        let _ = std::fs::remove_dir_all(&d);
    }
}
