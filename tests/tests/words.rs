//! No tracked file uses words that describe how the work on raypack was organised rather than
//! what the code does or what was measured: they mean nothing to a reader of the repository.
//! The lists live here, and this is the one file the scan skips.

use std::path::Path;
use std::process::Command;

/// Whole words, any case.
const WORDS: &[&str] = &["session", "sessions", "lent", "engineer", "engineers"];

/// Words that are organisational when a number follows: "call 3", "issue 11", "issues 4/5/6".
const NUMBERED: &[&str] = &["call", "calls", "issue", "issues"];

/// Phrases, any case, on word boundaries.
const PHRASES: &[&str] = &["device call", "h100 call", "h200 call", "the lead's"];

/// Literal strings, case as written: folders and variables of the machines the work ran on,
/// files that are not in the repository, machine-local absolute paths.
const LITERALS: &[&str] = &[
    "$OUT",
    ".carry",
    ".gl/",
    "PEERS.md",
    "GPU.md",
    "STYLE.md",
    "STYLE rule",
    "/work/",
    "/tmp/",
];

/// Paths the scan skips: this file (it holds the lists) and the fuzz corpus, whose files are
/// bytes a fuzzer made, not text anyone wrote.
fn skipped(path: &str) -> bool {
    path == "tests/tests/words.rs" || path.starts_with("assets/fuzz-corpus/")
}

fn is_word_char(c: Option<char>) -> bool {
    c.is_some_and(|c| c.is_alphanumeric() || c == '_')
}

/// Byte offsets of `needle` in `hay` standing on word boundaries at both ends (a boundary is
/// required only at an end whose character is itself a word character).
fn bounded_matches<'a>(hay: &'a str, needle: &'a str) -> impl Iterator<Item = usize> + 'a {
    let first = needle.chars().next();
    let last = needle.chars().last();
    hay.match_indices(needle).filter_map(move |(i, _)| {
        let before = hay[..i].chars().next_back();
        let after = hay[i + needle.len()..].chars().next();
        let left_ok = !is_word_char(first) || !is_word_char(before);
        let right_ok = !is_word_char(last) || !is_word_char(after);
        (left_ok && right_ok).then_some(i)
    })
}

/// What is wrong with one line, if anything.
fn findings(line: &str) -> Vec<String> {
    let lower = line.to_lowercase();
    let mut out = Vec::new();
    for w in WORDS.iter().chain(PHRASES) {
        if bounded_matches(&lower, w).next().is_some() {
            out.push(format!("'{w}'"));
        }
    }
    for w in NUMBERED {
        for i in bounded_matches(&lower, w) {
            let rest = &lower[i + w.len()..];
            let digits = rest.trim_start_matches(' ');
            if digits.len() < rest.len() && digits.starts_with(|c: char| c.is_ascii_digit()) {
                out.push(format!("'{w}' and a number"));
            }
        }
    }
    for lit in LITERALS {
        if bounded_matches(line, lit).next().is_some() {
            out.push(format!("'{lit}'"));
        }
    }
    // An issue or pull-request reference: '#' then digits, as a token of its own.
    for (i, _) in line.match_indices('#') {
        let before = line[..i].chars().next_back();
        let rest = &line[i + 1..];
        let digits = rest.len() - rest.trim_start_matches(|c: char| c.is_ascii_digit()).len();
        let after = rest[digits..].chars().next();
        let token_start = before.is_none_or(|c| c.is_whitespace() || "([{,;".contains(c));
        if digits > 0 && token_start && !is_word_char(after) {
            out.push(format!("'#{}'", &rest[..digits]));
        }
    }
    out
}

#[test]
fn the_scan_flags_the_words_and_spares_ordinary_ones() {
    let flagged = [
        "measured in the second session",
        "see call 3",
        "issues 4/5/6",
        "as issue 11 asks",
        "fixed in #12.",
        "no H100 was lent",
        "bring it in $OUT",
        "the binary in .carry/",
        "the loader in .gl/",
        "see PEERS.md",
        "/work/main/target",
        "written to /tmp/x",
        "the H200 call above",
        // Flagged by design: in prose, "calls N" reads as a count of device runs.
        "calls 6-7",
    ];
    for s in flagged {
        assert!(!findings(s).is_empty(), "not flagged: {s}");
    }
    let spared = [
        "a recall of 3 levels",
        "an equivalent tree",
        "the call site",
        "$OUTPUT and $out",
        "color #1f77b4, format {:#08x}",
        "tissue 5",
        "a 'bvh call'",
        "#[derive(Debug)]",
        "the lead (Pb) shield",
    ];
    for s in spared {
        assert!(
            findings(s).is_empty(),
            "flagged ordinary text: {s}: {:?}",
            findings(s)
        );
    }
}

#[test]
fn no_tracked_file_uses_organisation_words() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate sits in the workspace root");
    let out = Command::new("git")
        .args(["ls-files", "-z"])
        .current_dir(root)
        .output()
        .expect("git must be installed: this test lists the tracked files with `git ls-files`");
    assert!(
        out.status.success(),
        "`git ls-files` failed in {}: {}",
        root.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let files: Vec<String> = out
        .stdout
        .split(|b| *b == 0)
        .filter(|p| !p.is_empty())
        .map(|p| String::from_utf8_lossy(p).into_owned())
        .collect();
    assert!(
        files.len() > 10,
        "`git ls-files` listed only {} files",
        files.len()
    );
    let mut hits = Vec::new();
    let mut scanned = 0;
    for path in files.iter().filter(|p| !skipped(p)) {
        // A file deleted in the work tree but still in the index is not scanned.
        let Ok(bytes) = std::fs::read(root.join(path)) else {
            continue;
        };
        // Binary files (images, meshes) are not text anyone reads.
        if bytes.contains(&0) {
            continue;
        }
        let Ok(text) = std::str::from_utf8(&bytes) else {
            continue;
        };
        scanned += 1;
        for (n, line) in text.lines().enumerate() {
            for f in findings(line) {
                let excerpt: String = line.trim().chars().take(100).collect();
                hits.push(format!("{path}:{}: {f} in: {excerpt}", n + 1));
            }
        }
    }
    assert!(scanned > 10, "only {scanned} text files were scanned");
    assert!(
        hits.is_empty(),
        "{} line(s) describe how the work was organised; say what the code does or what was \
         measured instead:\n{}",
        hits.len(),
        hits.join("\n")
    );
}
