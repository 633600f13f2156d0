//! Byte spans into a task's source text.

use serde::{Deserialize, Serialize};

/// A half-open byte range `start..end` into the source text of one task file.
///
/// Spans are byte offsets (not characters), as pest and miette both count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Span {
    /// First byte of the span.
    pub start: usize,
    /// One past the last byte of the span.
    pub end: usize,
}

impl Span {
    /// A span from `start` to `end`; `end` is clamped to be at least `start`.
    ///
    /// ```
    /// use sigmatask::span::Span;
    /// let span = Span::new(3, 7);
    /// assert_eq!(span.len(), 4);
    /// assert_eq!(Span::new(5, 2).len(), 0);
    /// ```
    pub fn new(start: usize, end: usize) -> Span {
        Span {
            start,
            end: end.max(start),
        }
    }

    /// Length in bytes.
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    /// True when the span covers no byte.
    pub fn is_empty(&self) -> bool {
        self.start == self.end
    }

    /// The smallest span that covers both.
    ///
    /// ```
    /// use sigmatask::span::Span;
    /// assert_eq!(Span::new(2, 4).to(Span::new(8, 9)), Span::new(2, 9));
    /// ```
    pub fn to(self, other: Span) -> Span {
        Span::new(self.start.min(other.start), self.end.max(other.end))
    }

    /// The same span moved `offset` bytes to the right.
    pub fn shifted(self, offset: usize) -> Span {
        Span::new(self.start + offset, self.end + offset)
    }

    /// The 1-based line number of the span's start in `source`.
    ///
    /// ```
    /// use sigmatask::span::Span;
    /// assert_eq!(Span::new(6, 7).line_in("task\nab\ncd"), 2);
    /// ```
    pub fn line_in(&self, source: &str) -> usize {
        let end = self.start.min(source.len());
        source.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }
}

/// The line starts of a source, computed once: the line of a span in
/// O(log n) instead of a scan from the start (what keeps checking a file of
/// n statements linear).
#[derive(Debug, Clone)]
pub struct Lines {
    /// Byte offsets just after each `\n`.
    newlines: Vec<usize>,
}

impl Lines {
    /// Indexes `source`.
    pub fn new(source: &str) -> Lines {
        Lines {
            newlines: source
                .bytes()
                .enumerate()
                .filter(|&(_, b)| b == b'\n')
                .map(|(i, _)| i)
                .collect(),
        }
    }

    /// The line (from 1) on which `span` starts: as [`Span::line_in`].
    ///
    /// ```
    /// use sigmatask::span::{Lines, Span};
    /// let source = "task\nab\ncd";
    /// let lines = Lines::new(source);
    /// for start in 0..source.len() {
    ///     assert_eq!(lines.line_of(Span::new(start, start)), Span::new(start, start).line_in(source));
    /// }
    /// ```
    pub fn line_of(&self, span: Span) -> usize {
        self.newlines.partition_point(|&n| n < span.start) + 1
    }
}

impl From<Span> for miette::SourceSpan {
    fn from(span: Span) -> Self {
        miette::SourceSpan::new(span.start.into(), span.len())
    }
}
