//! Graph-file diagnostics: where a problem is, what it is, and how to fix it,
//! rendered the way rustc renders its errors.

use std::cell::Cell;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// One problem found in a graph file.
///
/// `line` and `column` are 1-based (columns count characters). A diagnostic
/// about something given on the command line (a `--set` override) has
/// `line == 0` and `column == 0`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Diagnostic {
    /// The graph file.
    pub file: PathBuf,
    /// 1-based line (0: not in the file).
    pub line: usize,
    /// 1-based column, in characters (0: not in the file).
    pub column: usize,
    /// Dotted path of the offending key, like `node "stats" inputs.tensor` or
    /// `node[1].rate_hz`.
    pub key: String,
    /// What is wrong.
    pub message: String,
    /// How to fix it, when there is a likely fix.
    pub help: Option<String>,
    /// The text of the source line, for the snippet (empty when not in the
    /// file); a window of it, marked with `...`, when the line is very long.
    pub source_line: String,
    /// How many characters of `source_line` to underline, from
    /// `snippet_column`.
    pub width: usize,
    /// 1-based column of the problem in `source_line`: `column`, unless the
    /// line was too long to show whole and `source_line` is a window of it.
    pub snippet_column: usize,
}

impl Diagnostic {
    /// Adds a help line.
    pub fn with_help(mut self, help: Option<String>) -> Diagnostic {
        self.help = help;
        self
    }

    /// Whether the diagnostic points into the file.
    pub fn in_file(&self) -> bool {
        self.line > 0
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "error: {}", self.message)?;
        if !self.in_file() {
            if !self.key.is_empty() {
                writeln!(f, "  --> command line: {}", self.key)?;
            }
            if let Some(help) = &self.help {
                writeln!(f, "   = help: {help}")?;
            }
            return Ok(());
        }
        let num = self.line.to_string();
        let pad = " ".repeat(num.len());
        writeln!(
            f,
            "{pad}--> {}:{}:{}",
            self.file.display(),
            self.line,
            self.column
        )?;
        writeln!(f, "{pad} |")?;
        writeln!(f, "{num} | {}", self.source_line)?;
        // Keep tabs as tabs so the carets line up under the text.
        let lead: String = self
            .source_line
            .chars()
            .take(self.snippet_column.saturating_sub(1))
            .map(|c| if c == '\t' { '\t' } else { ' ' })
            .collect();
        writeln!(f, "{pad} | {lead}{}", "^".repeat(self.width.max(1)))?;
        if let Some(help) = &self.help {
            writeln!(f, "{pad} = help: {help}")?;
        }
        Ok(())
    }
}

/// Every problem found in a graph file (never empty when returned as an
/// error).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GraphErrors {
    /// The graph file.
    pub file: PathBuf,
    /// The problems, in file order (command-line problems last).
    pub diagnostics: Vec<Diagnostic>,
}

impl GraphErrors {
    /// Number of problems.
    pub fn len(&self) -> usize {
        self.diagnostics.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.diagnostics.is_empty()
    }

    /// The problems.
    pub fn iter(&self) -> impl Iterator<Item = &Diagnostic> {
        self.diagnostics.iter()
    }
}

impl fmt::Display for GraphErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for d in &self.diagnostics {
            writeln!(f, "{d}")?;
        }
        let n = self.diagnostics.len();
        write!(
            f,
            "{n} error{} in {}",
            if n == 1 { "" } else { "s" },
            self.file.display()
        )
    }
}

impl std::error::Error for GraphErrors {}

/// Turns byte spans of one file into diagnostics.
pub(crate) struct SourceMap<'a> {
    file: &'a Path,
    text: &'a str,
    /// Byte offset of the start of each line.
    line_starts: Vec<usize>,
    /// Whether each line is ASCII (its columns are byte offsets).
    line_ascii: Vec<bool>,
}

/// Longest source line a diagnostic copies whole; a longer one is cut to a
/// window around the column, so that many diagnostics on one huge line
/// (a graph written on one line) cost their number, not times its length.
const MAX_SNIPPET_CHARS: usize = 240;
/// Characters of context kept before the column in a cut line.
const SNIPPET_BEFORE: usize = 80;

impl<'a> SourceMap<'a> {
    pub(crate) fn new(file: &'a Path, text: &'a str) -> SourceMap<'a> {
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        let line_ascii = (0..line_starts.len())
            .map(|l| {
                let end = line_starts.get(l + 1).copied().unwrap_or(text.len());
                text.as_bytes()[line_starts[l]..end].is_ascii()
            })
            .collect();
        SourceMap {
            file,
            text,
            line_starts,
            line_ascii,
        }
    }

    pub(crate) fn file(&self) -> &Path {
        self.file
    }

    /// 1-based line and column (in characters) of a byte offset.
    pub(crate) fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = self.floor_char_boundary(offset.min(self.text.len()));
        let line = self.line_starts.partition_point(|&s| s <= offset) - 1;
        let start = self.line_starts[line];
        let column = if self.line_ascii[line] {
            offset - start + 1
        } else {
            self.text[start..offset].chars().count() + 1
        };
        (line + 1, column)
    }

    fn floor_char_boundary(&self, mut i: usize) -> usize {
        while !self.text.is_char_boundary(i) {
            i -= 1;
        }
        i
    }

    /// Text of a 1-based line, without its line ending.
    pub(crate) fn line_text(&self, line: usize) -> &'a str {
        let start = self.line_starts[line - 1];
        let end = self
            .line_starts
            .get(line)
            .copied()
            .unwrap_or(self.text.len());
        self.text[start..end].trim_end_matches(['\n', '\r'])
    }

    /// A diagnostic at a byte span.
    pub(crate) fn at(
        &self,
        span: Range<usize>,
        key: impl Into<String>,
        message: impl Into<String>,
    ) -> Diagnostic {
        let (line, column) = self.line_col(span.start);
        let full_line = self.line_text(line);
        let end = self.floor_char_boundary(span.end.min(self.text.len()));
        let start = self.floor_char_boundary(span.start.min(end));
        // Underline up to the end of the span or of its first line (counted
        // no further than a snippet shows).
        let width = self.text[start..end]
            .split('\n')
            .next()
            .unwrap_or("")
            .trim_end_matches('\r')
            .chars()
            .take(MAX_SNIPPET_CHARS)
            .count();
        let (source_line, shown_column) = snippet(full_line, column);
        let width = width.min(source_line.chars().count().saturating_sub(shown_column - 1));
        Diagnostic {
            file: self.file.to_path_buf(),
            line,
            column,
            key: key.into(),
            message: message.into(),
            help: None,
            source_line,
            width: width.max(1),
            snippet_column: shown_column,
        }
    }

    /// A diagnostic about the command line, not the file.
    pub(crate) fn command_line(
        &self,
        key: impl Into<String>,
        message: impl Into<String>,
    ) -> Diagnostic {
        Diagnostic {
            file: self.file.to_path_buf(),
            line: 0,
            column: 0,
            key: key.into(),
            message: message.into(),
            help: None,
            source_line: String::new(),
            width: 0,
            snippet_column: 0,
        }
    }
}

/// The text a diagnostic shows of `line` and the 1-based column of
/// `column` in it: the line itself, or for a line over
/// [`MAX_SNIPPET_CHARS`], a window around the column marked with `...`.
fn snippet(line: &str, column: usize) -> (String, usize) {
    // Byte length bounds the character count: short lines are not counted.
    if line.len() <= MAX_SNIPPET_CHARS || line.chars().count() <= MAX_SNIPPET_CHARS {
        return (line.to_string(), column);
    }
    let skip = column.saturating_sub(1 + SNIPPET_BEFORE);
    let mut text = String::new();
    let mut shown = column - skip;
    if skip > 0 {
        text.push_str("...");
        shown += 3;
    }
    let mut rest = line.chars().skip(skip);
    text.extend(rest.by_ref().take(MAX_SNIPPET_CHARS));
    if rest.next().is_some() {
        text.push_str("...");
    }
    (text, shown)
}

/// Longest word (in characters) that gets a "did you mean": a longer one is
/// not a typo of a name, and comparing it costs its length squared.
pub(crate) const MAX_SUGGEST_CHARS: usize = 64;
/// Most candidates compared with one word (those of a plausible length).
pub(crate) const MAX_CANDIDATES: usize = 1_000;
/// Most comparison work, in edit-distance table cells, that the suggestions
/// of one graph load may cost together: a graph with 100,000 mistyped
/// references gets suggestions for the first ones and plain errors after.
pub(crate) const SUGGEST_BUDGET_CELLS: usize = 4_000_000;

/// "Did you mean" with a budget shared by every suggestion of one load, so
/// that suggestions cost at most [`SUGGEST_BUDGET_CELLS`] whatever the graph.
pub(crate) struct Suggester {
    cells_left: Cell<usize>,
}

impl Suggester {
    /// A fresh budget.
    pub(crate) fn new() -> Suggester {
        Suggester {
            cells_left: Cell::new(SUGGEST_BUDGET_CELLS),
        }
    }

    /// The candidate closest to `word`, within this load's budget.
    pub(crate) fn closest<'c>(
        &self,
        word: &str,
        candidates: impl IntoIterator<Item = &'c str>,
    ) -> Option<&'c str> {
        let mut left = self.cells_left.get();
        let found = closest_within(word, candidates, &mut left);
        self.cells_left.set(left);
        found
    }

    /// `did you mean `x`?` for the closest candidate, within the budget.
    pub(crate) fn did_you_mean<'c>(
        &self,
        word: &str,
        candidates: impl IntoIterator<Item = &'c str>,
    ) -> Option<String> {
        self.closest(word, candidates)
            .map(|c| format!("did you mean `{c}`?"))
    }
}

/// The closest candidate within edit distance a third of `word`'s length,
/// comparing at most [`MAX_CANDIDATES`] candidates of a plausible length and
/// spending at most `cells` table cells (decremented).
fn closest_within<'c>(
    word: &str,
    candidates: impl IntoIterator<Item = &'c str>,
    cells: &mut usize,
) -> Option<&'c str> {
    // Byte length bounds the character count: no counting past the cap.
    if word.len() > 4 * MAX_SUGGEST_CHARS {
        return None;
    }
    let n = word.chars().count();
    if n > MAX_SUGGEST_CHARS {
        return None;
    }
    let limit = 1.max(n / 3);
    let mut best: Option<(usize, &str)> = None;
    let mut compared = 0;
    for c in candidates {
        if compared >= MAX_CANDIDATES {
            break;
        }
        if c == word || c.len() > 4 * (n + limit) {
            continue;
        }
        let m = c.chars().count();
        // The length difference is a lower bound of the distance.
        if m.abs_diff(n) > limit {
            continue;
        }
        let cost = (n + 1) * (m + 1);
        if cost > *cells {
            *cells = 0;
            break;
        }
        *cells -= cost;
        compared += 1;
        let d = if c.eq_ignore_ascii_case(word) {
            0
        } else {
            strsim::osa_distance(word, c)
        };
        if d <= limit && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c)
}

/// The candidate closest to `word`, if it is close enough to be a likely
/// typo. Bounded per call (word length, candidates); for a small fixed list
/// such as a table's allowed keys.
pub(crate) fn closest<'c>(
    word: &str,
    candidates: impl IntoIterator<Item = &'c str>,
) -> Option<&'c str> {
    let mut cells = MAX_CANDIDATES * (MAX_SUGGEST_CHARS + 1) * (MAX_SUGGEST_CHARS + 1);
    closest_within(word, candidates, &mut cells)
}

/// `did you mean `x`?` for the closest candidate, if any.
pub(crate) fn did_you_mean<'c>(
    word: &str,
    candidates: impl IntoIterator<Item = &'c str>,
) -> Option<String> {
    closest(word, candidates).map(|c| format!("did you mean `{c}`?"))
}

/// `a, b, c, and N more`: a list for a help line, at most `max` names.
pub(crate) fn short_list<'a>(names: impl ExactSizeIterator<Item = &'a str>, max: usize) -> String {
    let total = names.len();
    let mut text: Vec<String> = names.take(max).map(String::from).collect();
    if total > max {
        text.push(format!("and {} more", total - max));
    }
    text.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_map_to_one_based_char_columns() {
        let text = "a = 1\nné = \"x\"\n";
        let map = SourceMap::new(Path::new("g.toml"), text);
        assert_eq!(map.line_col(0), (1, 1));
        assert_eq!(map.line_col(6), (2, 1));
        // `=` after the two-byte `é` is the 4th character.
        let eq = text.rfind('=').unwrap();
        assert_eq!(map.line_col(eq), (2, 4));
        assert_eq!(map.line_text(2), "né = \"x\"");
    }

    #[test]
    fn renders_like_rustc() {
        let text = "[[node]]\ninputs = { tensor = \"radr/tensor\" }\n";
        let map = SourceMap::new(Path::new("graphs/demo.toml"), text);
        let start = text.find("\"radr").unwrap();
        let d = map
            .at(
                start..start + 13,
                "node \"stats\" inputs.tensor",
                "no node `radr`",
            )
            .with_help(Some("did you mean `radar/tensor`?".into()));
        let errors = GraphErrors {
            file: "graphs/demo.toml".into(),
            diagnostics: vec![d],
        };
        let want = "error: no node `radr`\n \
                    --> graphs/demo.toml:2:21\n  \
                    |\n\
                    2 | inputs = { tensor = \"radr/tensor\" }\n  \
                    |                     ^^^^^^^^^^^^^\n  \
                    = help: did you mean `radar/tensor`?\n\n\
                    1 error in graphs/demo.toml";
        assert_eq!(errors.to_string(), want);
    }

    #[test]
    fn suggestions_need_a_close_match() {
        assert_eq!(closest("rate_hzz", ["rate_hz", "sync"]), Some("rate_hz"));
        assert_eq!(closest("zzz", ["rate_hz", "sync"]), None);
    }
}
