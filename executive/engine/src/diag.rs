//! Located diagnostics (`file:line:col: error: message`) and "did you mean" suggestions.

use std::fmt;
use std::sync::Arc;

/// A position in a source file; `line` and `col` start at 1.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Span {
    pub file: Arc<str>,
    pub line: u32,
    pub col: u32,
}

impl Span {
    pub fn new(file: &Arc<str>, line: u32, col: u32) -> Self {
        Span {
            file: file.clone(),
            line,
            col,
        }
    }
    /// The start of a file (for problems that have no better place, like a missing file).
    pub fn file_start(file: &Arc<str>) -> Self {
        Span::new(file, 1, 1)
    }
}

impl fmt::Display for Span {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}", self.file, self.line, self.col)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Severity {
    Error,
    Warning,
}

/// One problem found while loading a mission or a test file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostic {
    pub severity: Severity,
    pub span: Span,
    pub message: String,
}

impl Diagnostic {
    pub fn error(span: &Span, message: impl Into<String>) -> Self {
        Diagnostic {
            severity: Severity::Error,
            span: span.clone(),
            message: message.into(),
        }
    }
    pub fn warning(span: &Span, message: impl Into<String>) -> Self {
        Diagnostic {
            severity: Severity::Warning,
            span: span.clone(),
            message: message.into(),
        }
    }
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sev = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        write!(f, "{}: {sev}: {}", self.span, self.message)
    }
}

/// Loading failed: every error found (and the warnings), sorted by file, line and column.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub struct LoadError {
    pub diagnostics: Vec<Diagnostic>,
}

impl LoadError {
    pub fn new(mut diagnostics: Vec<Diagnostic>) -> Self {
        sort_diagnostics(&mut diagnostics);
        LoadError { diagnostics }
    }
    pub fn errors(&self) -> impl Iterator<Item = &Diagnostic> {
        self.diagnostics.iter().filter(|d| d.is_error())
    }
    pub fn error_count(&self) -> usize {
        self.errors().count()
    }
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.diagnostics.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{d}")?;
        }
        Ok(())
    }
}

/// Orders by file, line, column; errors before warnings at one place; removes duplicates.
pub fn sort_diagnostics(d: &mut Vec<Diagnostic>) {
    d.sort_by(|a, b| (&a.span, a.severity, &a.message).cmp(&(&b.span, b.severity, &b.message)));
    d.dedup();
}

/// Levenshtein distance on characters, ASCII case-insensitive.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().map(|c| c.to_ascii_lowercase()).collect();
    let b: Vec<char> = b.chars().map(|c| c.to_ascii_lowercase()).collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.iter().enumerate() {
        cur[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// The closest candidate within an edit distance of about a third of the word's length.
pub fn suggest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).max(1) + 1;
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        if c == word {
            continue;
        }
        let d = edit_distance(word, c);
        let close = d <= limit
            || c.to_ascii_lowercase()
                .starts_with(&word.to_ascii_lowercase());
        if close && best.is_none_or(|(bd, bc)| d < bd || (d == bd && c < bc)) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c)
}

/// `" (did you mean 'X'?)"`, or an empty string.
pub fn did_you_mean<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> String {
    match suggest(word, candidates) {
        Some(s) => format!(" (did you mean '{s}'?)"),
        None => String::new(),
    }
}

/// Largest mission or test file read, bytes (a mission is a few kB; this stops `/dev/zero`).
pub const MAX_SOURCE_BYTES: u64 = 16 << 20;

/// The UTF-8 byte-order mark that some editors (Windows Notepad) write at the start of a file.
const UTF8_BOM: &[u8] = b"\xEF\xBB\xBF";

/// Line and column (from 1; columns count characters) just after `before`, the valid UTF-8
/// text that precedes a place in a file.
fn line_col_after(before: &[u8]) -> (u32, u32) {
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let line_start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |i| i + 1);
    let col = String::from_utf8_lossy(&before[line_start..])
        .chars()
        .count()
        + 1;
    (line as u32, col as u32)
}

/// Reads a mission or test file as UTF-8 text, or says why not at the place it went wrong
/// (`file` is the name the diagnostics use): a path that is no regular file (a directory, a
/// device, a pipe), a file larger than [`MAX_SOURCE_BYTES`], bytes that are not UTF-8 (at
/// the line and column of the first bad byte), or a NUL character (at its line and column:
/// no text file has one, a file that does is binary or corrupted). A leading UTF-8
/// byte-order mark is dropped, so such a file reads (and is located) exactly like one
/// without it.
pub fn read_source(path: &std::path::Path, file: &Arc<str>) -> Result<String, Diagnostic> {
    use std::io::Read;
    let start = Span::file_start(file);
    let fail = |what: String| Diagnostic::error(&start, format!("cannot read: {what}"));
    let f = std::fs::File::open(path).map_err(|e| fail(e.to_string()))?;
    let meta = f.metadata().map_err(|e| fail(e.to_string()))?;
    if !meta.is_file() {
        return Err(fail(
            "not a regular file (a directory, device or pipe)".into(),
        ));
    }
    let mut bytes = Vec::new();
    f.take(MAX_SOURCE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| fail(e.to_string()))?;
    if bytes.len() as u64 > MAX_SOURCE_BYTES {
        return Err(fail(format!("larger than {} MiB", MAX_SOURCE_BYTES >> 20)));
    }
    if bytes.starts_with(UTF8_BOM) {
        bytes.drain(..UTF8_BOM.len());
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        let good = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        // Columns count characters, as in every other diagnostic.
        let (line, col) = line_col_after(good);
        Diagnostic::error(
            &Span::new(file, line, col),
            "not UTF-8 text: a byte here is no UTF-8 character",
        )
    })?;
    if let Some(at) = text.find('\0') {
        let (line, col) = line_col_after(&text.as_bytes()[..at]);
        return Err(Diagnostic::error(
            &Span::new(file, line, col),
            "not text: a NUL byte (0x00) here (a binary or corrupted file?)",
        ));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distances() {
        assert_eq!(edit_distance("Sequnce", "Sequence"), 1);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("wait", "Wait"), 0);
    }

    #[test]
    fn suggestions() {
        let kinds = ["Sequence", "SequenceWithMemory", "Fallback", "Wait"];
        assert_eq!(suggest("Sequnce", kinds), Some("Sequence"));
        assert_eq!(suggest("wait", kinds), Some("Wait"));
        assert_eq!(suggest("Fallbak", kinds), Some("Fallback"));
        assert_eq!(suggest("Zzzzzz", kinds), None);
        assert_eq!(
            did_you_mean("duraton_s", ["duration_s"]),
            " (did you mean 'duration_s'?)"
        );
    }

    #[test]
    fn diagnostics_print_file_line_col() {
        let f: Arc<str> = Arc::from("trees/x.yaml");
        let d = Diagnostic::error(&Span::new(&f, 3, 7), "unknown node kind 'Foo'");
        assert_eq!(
            d.to_string(),
            "trees/x.yaml:3:7: error: unknown node kind 'Foo'"
        );
    }

    #[test]
    fn read_source_places_a_non_utf8_byte_and_refuses_devices() {
        let dir = std::env::temp_dir().join(format!("catena-read-source-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f: Arc<str> = Arc::from("m.yaml");
        let p = dir.join("m.yaml");
        let mut bytes = "a: 1\nb: \u{e9}t\u{e9} ".as_bytes().to_vec();
        bytes.push(0xff);
        std::fs::write(&p, bytes).unwrap();
        let d = read_source(&p, &f).unwrap_err();
        assert_eq!((d.span.line, d.span.col), (2, 8), "{d}");
        let d = read_source(&dir, &f).unwrap_err();
        assert!(d.message.contains("not a regular file"), "{d}");
        std::fs::write(&p, "mission: x\n").unwrap();
        assert_eq!(read_source(&p, &f).unwrap(), "mission: x\n");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn read_source_drops_a_utf8_bom_and_refuses_a_nul_at_its_place() {
        let dir = std::env::temp_dir().join(format!("catena-read-bom-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f: Arc<str> = Arc::from("m.yaml");
        let p = dir.join("m.yaml");
        std::fs::write(&p, b"\xEF\xBB\xBFmission: x\n").unwrap();
        assert_eq!(read_source(&p, &f).unwrap(), "mission: x\n");
        // A BOM alone is an empty file; one that is not at the start stays (YAML decides).
        std::fs::write(&p, b"\xEF\xBB\xBF").unwrap();
        assert_eq!(read_source(&p, &f).unwrap(), "");
        std::fs::write(&p, b"a: 1\n\xEF\xBB\xBF").unwrap();
        assert_eq!(read_source(&p, &f).unwrap(), "a: 1\n\u{feff}");
        // The NUL is placed in characters, after a dropped BOM like every other place.
        std::fs::write(&p, "\u{feff}a: 1\nb: \u{e9}t\0\n".as_bytes()).unwrap();
        let d = read_source(&p, &f).unwrap_err();
        assert_eq!((d.span.line, d.span.col), (2, 6), "{d}");
        assert!(d.message.contains("NUL"), "{d}");
        std::fs::write(&p, b"\0").unwrap();
        let d = read_source(&p, &f).unwrap_err();
        assert_eq!((d.span.line, d.span.col), (1, 1), "{d}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
