//! Docs and sources describe the product, not how it got there: no work-period labels, no
//! dates or clock times, no commit hashes. History lives in git.
//!
//! Walks `README.md`, `docs/**/*.md`, `scenes/*.ron`, every `Cargo.toml` and every `.rs` file
//! under `src/`, `tests/`, `benches/` and `crates/` (skipping `target/` and `.git/`), and
//! fails naming `file:line` and the offending token for:
//!
//! * a work-period label: the word "session" followed by whitespace and a number (any case);
//! * a date `20YY-MM-DD` or a clock time `H:MM UTC` / `HH:MM UTC`;
//! * a commit-hash-like token: a whole word of 7 to 40 lowercase hex digits that holds at
//!   least one digit and at least one letter `a`–`f`, unless it is the body of a `0x` literal
//!   or a `#rrggbb` colour. A word is delimited by characters that are not ASCII
//!   alphanumerics or `_`, so identifiers such as `f32` or `x0a1b2c3d_y` never match.
//!
//! The patterns are hand-rolled matchers over bytes (no regex dependency). This file is left
//! out of the scan: its own unit test spells out examples of every pattern.

use std::fs;
use std::path::{Path, PathBuf};

/// The label word, built from pieces so that this file does not contain it.
fn label_word() -> String {
    ["ses", "sion"].concat()
}

/// The time-zone word after a clock time, built from pieces for the same reason.
fn zone_word() -> String {
    ["U", "TC"].concat()
}

fn is_word_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

/// Work-period labels: the label word (any case, as a whole word) then whitespace then a digit.
fn find_labels(line: &str, out: &mut Vec<String>) {
    let lower = line.to_ascii_lowercase();
    let bytes = lower.as_bytes();
    let word = label_word();
    let mut from = 0;
    while let Some(k) = lower[from..].find(&word) {
        let start = from + k;
        let end = start + word.len();
        from = end;
        if start > 0 && is_word_byte(bytes[start - 1]) {
            continue;
        }
        let mut j = end;
        while j < bytes.len() && bytes[j].is_ascii_whitespace() {
            j += 1;
        }
        if j > end && j < bytes.len() && bytes[j].is_ascii_digit() {
            let mut e = j;
            while e < bytes.len() && bytes[e].is_ascii_digit() {
                e += 1;
            }
            out.push(line[start..e].to_string());
        }
    }
}

/// Dates `20YY-MM-DD` as whole words.
fn find_dates(line: &str, out: &mut Vec<String>) {
    let b = line.as_bytes();
    const SHAPE: &[u8] = b"20dd-dd-dd";
    if b.len() < SHAPE.len() {
        return;
    }
    for s in 0..=b.len() - SHAPE.len() {
        let fits = SHAPE.iter().enumerate().all(|(k, &c)| match c {
            b'd' => b[s + k].is_ascii_digit(),
            _ => b[s + k] == c,
        });
        let before_ok = s == 0 || !is_word_byte(b[s - 1]);
        let after = s + SHAPE.len();
        let after_ok = after == b.len() || !is_word_byte(b[after]);
        if fits && before_ok && after_ok {
            out.push(line[s..after].to_string());
        }
    }
}

/// Clock times `H:MM` or `HH:MM` followed by one space and the time-zone word.
fn find_times(line: &str, out: &mut Vec<String>) {
    let b = line.as_bytes();
    let zone = format!(" {}", zone_word());
    let mut from = 0;
    while let Some(k) = line[from..].find(&zone) {
        let z = from + k;
        from = z + zone.len();
        let zone_end = z + zone.len();
        if zone_end < b.len() && is_word_byte(b[zone_end]) {
            continue;
        }
        // `..d:dd` right before the space
        if z < 4 || b[z - 3] != b':' || !b[z - 2].is_ascii_digit() || !b[z - 1].is_ascii_digit() {
            continue;
        }
        let mut h = z - 3;
        let mut digits = 0;
        while h > 0 && b[h - 1].is_ascii_digit() && digits < 3 {
            h -= 1;
            digits += 1;
        }
        let before_ok = h == 0 || !is_word_byte(b[h - 1]);
        if (1..=2).contains(&digits) && before_ok {
            out.push(line[h..zone_end].to_string());
        }
    }
}

/// Whole words of 7–40 lowercase hex digits with at least one digit and one letter a–f, not
/// the body of a `0x` literal nor a `#` colour.
fn find_hashes(line: &str, out: &mut Vec<String>) {
    let b = line.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if !is_word_byte(b[i]) {
            i += 1;
            continue;
        }
        let start = i;
        while i < b.len() && is_word_byte(b[i]) {
            i += 1;
        }
        let word = &b[start..i];
        let hex = word
            .iter()
            .all(|c| c.is_ascii_digit() || (b'a'..=b'f').contains(c));
        if !hex || !(7..=40).contains(&word.len()) {
            continue;
        }
        let has_digit = word.iter().any(u8::is_ascii_digit);
        let has_letter = word.iter().any(|c| (b'a'..=b'f').contains(c));
        if !has_digit || !has_letter {
            continue;
        }
        // A `0x…` literal is one word holding an `x`, so it never reaches this point; a
        // `#rrggbb` colour (or `#rrggbbaa`) is skipped here.
        if start > 0 && b[start - 1] == b'#' {
            continue;
        }
        out.push(String::from_utf8_lossy(word).into_owned());
    }
}

fn hits(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    find_labels(line, &mut out);
    find_dates(line, &mut out);
    find_times(line, &mut out);
    find_hashes(line, &mut out);
    out
}

fn walk(dir: &Path, keep: &dyn Fn(&Path) -> bool, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if p.is_dir() {
            if name != "target" && name != ".git" {
                walk(&p, keep, out);
            }
        } else if keep(&p) {
            out.push(p);
        }
    }
}

fn has_ext(p: &Path, ext: &str) -> bool {
    p.extension().and_then(|e| e.to_str()) == Some(ext)
}

fn files(root: &Path) -> Vec<PathBuf> {
    let mut out = vec![root.join("README.md")];
    walk(&root.join("docs"), &|p| has_ext(p, "md"), &mut out);
    walk(&root.join("scenes"), &|p| has_ext(p, "ron"), &mut out);
    for dir in ["src", "tests", "benches", "crates"] {
        walk(&root.join(dir), &|p| has_ext(p, "rs"), &mut out);
    }
    out.push(root.join("Cargo.toml"));
    walk(
        &root.join("crates"),
        &|p| p.file_name().and_then(|n| n.to_str()) == Some("Cargo.toml"),
        &mut out,
    );
    let this_file = root.join("tests").join("history_free.rs");
    out.retain(|p| p.is_file() && *p != this_file);
    out
}

#[test]
fn docs_and_sources_carry_no_history() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let files = files(root);
    assert!(
        files.iter().any(|p| p.ends_with("README.md")) && files.len() > 20,
        "the walk found only {} files under {}",
        files.len(),
        root.display()
    );
    let mut report = Vec::new();
    for path in &files {
        let Ok(text) = fs::read_to_string(path) else {
            continue;
        };
        let rel = path
            .strip_prefix(root)
            .unwrap_or(path)
            .display()
            .to_string();
        for (n, line) in text.lines().enumerate() {
            for hit in hits(line) {
                report.push(format!("{rel}:{}: {hit}", n + 1));
            }
        }
    }
    assert!(
        report.is_empty(),
        "{} history marks (work-period labels, dates, times, commit hashes):\n{}",
        report.len(),
        report.join("\n")
    );
}

#[test]
fn the_matchers_find_what_they_should_and_nothing_else() {
    let label = label_word();
    let zone = zone_word();
    let found = |s: &str| hits(s);
    // work-period labels, any case, whole word
    assert_eq!(found(&format!("see {label} 16")), [format!("{label} 16")]);
    assert_eq!(found(&format!("({}  9)", label.to_uppercase())).len(), 1);
    assert!(found(&format!("{label}s 3 and sub{label} 4, {label} one")).is_empty());
    // dates and clock times
    assert_eq!(found("on 2031-07-04, late"), ["2031-07-04"]);
    assert!(found("x2031-07-04 and 1999-01-01 and 2031-07-044").is_empty());
    assert_eq!(found(&format!("at 9:05 {zone}.")), [format!("9:05 {zone}")]);
    assert_eq!(found(&format!("14:07 {zone}")), [format!("14:07 {zone}")]);
    assert!(found(&format!("ratio 1:05 or 114:07 {zone} or 14:07 {zone}x")).is_empty());
    // commit-hash-like tokens
    assert_eq!(found("fixed in `a1b2c3d`"), ["a1b2c3d"]);
    assert_eq!(
        found("0123456789abcdef0123456789abcdef01234567"),
        ["0123456789abcdef0123456789abcdef01234567"]
    );
    assert!(found("0xdeadbeef1 and 0X1a2b3c4d5 and #a1b2c3 and #1a2b3c4d").is_empty());
    assert!(found("1234567 deadbeef abcdefa a1b2c3 f32 f64 x0a1b2c3d_e").is_empty());
    assert!(found("A1B2C3D4 (upper case is not a git hash)").is_empty());
    // 41 hex digits is too long for a hash
    assert!(found("0123456789abcdef0123456789abcdef012345678").is_empty());
}
