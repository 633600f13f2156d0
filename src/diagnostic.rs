//! Diagnostics as data: a stable code, a message, labelled spans and a help
//! line. Stages (syntax, check, cell loading) produce them; they become text
//! only at the edge, through [`render`], so tests compare plain data or
//! colourless renderings.

use crate::span::Span;
use std::fmt;

/// How bad a diagnostic is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// The task cannot run.
    Error,
    /// The task can run, but something is probably not what was meant.
    Warning,
}

/// A labelled span of a diagnostic.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// Where.
    pub span: Span,
    /// What is there.
    pub text: String,
    /// The primary label marks the error itself; the others give context.
    pub primary: bool,
}

/// One diagnostic about one source file.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// A stable code, for example `sigmatask::check::unknown_part`.
    pub code: &'static str,
    /// One sentence, lower case, no final period.
    pub message: String,
    /// Error or warning.
    pub severity: Severity,
    /// The primary label first, then any secondary ones.
    pub labels: Vec<Label>,
    /// What to do about it.
    pub help: Option<String>,
    /// Where in another file the trouble lies (a cell file the task
    /// names), drawn after the task's own lines.
    pub elsewhere: Option<Box<Elsewhere>>,
}

/// A labelled span in a file other than the task's.
#[derive(Debug, Clone, PartialEq)]
pub struct Elsewhere {
    /// The file's name as shown.
    pub name: String,
    /// Its text.
    pub text: String,
    /// Where.
    pub span: Span,
    /// What is there.
    pub label: String,
}

impl Diagnostic {
    /// An error with a code and a message, and no label yet.
    ///
    /// ```
    /// use sigmatask::diagnostic::Diagnostic;
    /// use sigmatask::span::Span;
    /// let d = Diagnostic::error("sigmatask::check::unknown_part", "unknown part `obj3`")
    ///     .with_label(Span::new(10, 14), "not declared")
    ///     .with_help("declare it with `part obj3 = box(…)`");
    /// assert_eq!(d.labels.len(), 1);
    /// assert!(d.labels[0].primary);
    /// ```
    pub fn error(code: &'static str, message: impl Into<String>) -> Diagnostic {
        Diagnostic {
            code,
            message: message.into(),
            severity: Severity::Error,
            labels: Vec::new(),
            help: None,
            elsewhere: None,
        }
    }

    /// The same diagnostic as a warning.
    pub fn warning(mut self) -> Diagnostic {
        self.severity = Severity::Warning;
        self
    }

    /// Adds a label; the first label added is the primary one.
    pub fn with_label(mut self, span: Span, text: impl Into<String>) -> Diagnostic {
        let primary = self.labels.is_empty();
        self.labels.push(Label {
            span,
            text: text.into(),
            primary,
        });
        self
    }

    /// Points also into another file (see [`Elsewhere`]).
    ///
    /// ```
    /// use sigmatask::diagnostic::{render, Diagnostic, Elsewhere, Style};
    /// use sigmatask::span::Span;
    /// let cell = "name = \"c\"\nmax_openi\n";
    /// let d = Diagnostic::error("sigmatask::check::cell_file", "c.toml is not valid")
    ///     .with_label(Span::new(12, 20), "this cell description")
    ///     .with_elsewhere(Elsewhere { name: "c.toml".into(), text: cell.into(),
    ///         span: Span::new(11, 20), label: "expected `=`".into() });
    /// let text = render(&[d], "t.task", "task t\ncell \"c.toml\"\n", Style::Plain, 80);
    /// assert!(text.contains("c.toml:2:1") && text.contains("expected `=`"), "{text}");
    /// ```
    pub fn with_elsewhere(mut self, elsewhere: Elsewhere) -> Diagnostic {
        self.elsewhere = Some(Box::new(elsewhere));
        self
    }

    /// Adds a help line.
    pub fn with_help(mut self, help: impl Into<String>) -> Diagnostic {
        self.help = Some(help.into());
        self
    }

    /// The primary span, if the diagnostic has any label.
    pub fn primary_span(&self) -> Option<Span> {
        self.labels.iter().find(|l| l.primary).map(|l| l.span)
    }

    /// True for errors.
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

/// A diagnostic bound to its source text, in the form miette renders.
struct Bound<'a> {
    diagnostic: &'a Diagnostic,
    source: &'a Indexed<'a>,
    elsewhere: Option<ElsewhereReport>,
}

/// A source with its line starts, computed once per rendering: miette reads
/// a window of a few lines around each span instead of scanning the file
/// from its start for each diagnostic (which made rendering n diagnostics of
/// an n-line file quadratic). The window is cut at line starts and wide
/// enough for the context miette asks for, and the contents it returns are
/// shifted back, so the rendering is the same as over the whole file.
struct Indexed<'a> {
    name: &'a str,
    text: &'a str,
    /// The byte offset where each line starts (after `\n`, `\r\n`, or a lone
    /// `\r`, as miette counts lines).
    starts: Vec<usize>,
}

impl<'a> Indexed<'a> {
    fn new(name: &'a str, text: &'a str) -> Indexed<'a> {
        let bytes = text.as_bytes();
        let mut starts = vec![0];
        let mut i = 0;
        while i < bytes.len() {
            match bytes[i] {
                b'\n' => starts.push(i + 1),
                b'\r' if bytes.get(i + 1) == Some(&b'\n') => {
                    starts.push(i + 2);
                    i += 1;
                }
                b'\r' => starts.push(i + 1),
                _ => {}
            }
            i += 1;
        }
        Indexed { name, text, starts }
    }

    /// The line (from 0) holding byte `offset`.
    fn line_of(&self, offset: usize) -> usize {
        self.starts
            .partition_point(|&s| s <= offset)
            .saturating_sub(1)
    }
}

impl miette::SourceCode for Indexed<'_> {
    fn read_span<'b>(
        &'b self,
        span: &miette::SourceSpan,
        before: usize,
        after: usize,
    ) -> Result<Box<dyn miette::SpanContents<'b> + 'b>, miette::MietteError> {
        let bytes = self.text.as_bytes();
        let first = self.line_of(span.offset()).saturating_sub(before + 2);
        let last = self.line_of(span.offset() + span.len()) + after + 3;
        let from = self.starts[first];
        let to = self.starts.get(last).copied().unwrap_or(bytes.len());
        let window = &bytes[from..to];
        let shifted = miette::SourceSpan::new((span.offset() - from).into(), span.len());
        let inner = match miette::SourceCode::read_span(window, &shifted, before, after) {
            Ok(inner) => inner,
            // Out of the window (a span past the end): read the whole file.
            Err(_) => return miette::SourceCode::read_span(bytes, span, before, after),
        };
        let data = inner.data();
        let offset = data.as_ptr() as usize - bytes.as_ptr() as usize;
        Ok(Box::new(miette::MietteSpanContents::new_named(
            self.name.to_string(),
            &bytes[offset..offset + data.len()],
            miette::SourceSpan::new(offset.into(), data.len()),
            inner.line() + first,
            inner.column(),
            inner.line_count() + first,
        )))
    }
}

impl fmt::Debug for Bound<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.diagnostic, f)
    }
}

impl fmt::Display for Bound<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self.diagnostic, f)
    }
}

impl std::error::Error for Bound<'_> {}

impl miette::Diagnostic for Bound<'_> {
    fn code<'b>(&'b self) -> Option<Box<dyn fmt::Display + 'b>> {
        Some(Box::new(self.diagnostic.code))
    }

    fn severity(&self) -> Option<miette::Severity> {
        Some(match self.diagnostic.severity {
            Severity::Error => miette::Severity::Error,
            Severity::Warning => miette::Severity::Warning,
        })
    }

    fn help<'b>(&'b self) -> Option<Box<dyn fmt::Display + 'b>> {
        self.diagnostic
            .help
            .as_ref()
            .map(|h| Box::new(h) as Box<dyn fmt::Display>)
    }

    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        Some(self.source)
    }

    fn related<'b>(&'b self) -> Option<Box<dyn Iterator<Item = &'b dyn miette::Diagnostic> + 'b>> {
        self.elsewhere
            .as_ref()
            .map(|e| Box::new(std::iter::once(e as &dyn miette::Diagnostic)) as Box<_>)
    }

    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        let source_len = self.source.text.len();
        Some(Box::new(self.diagnostic.labels.iter().map(move |label| {
            // A span past the end (an error at end of input) is clamped so
            // that miette can still point at the last line.
            let start = label.span.start.min(source_len);
            let end = label.span.end.min(source_len);
            let span = Span::new(start, end);
            if label.primary {
                miette::LabeledSpan::new_primary_with_span(Some(label.text.clone()), span)
            } else {
                miette::LabeledSpan::new_with_span(Some(label.text.clone()), span)
            }
        })))
    }
}

/// The other file's part of a diagnostic, as miette draws a related one.
struct ElsewhereReport {
    source: miette::NamedSource<String>,
    span: Span,
    label: String,
}

impl fmt::Debug for ElsewhereReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.label)
    }
}

impl fmt::Display for ElsewhereReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "in {}", self.source.name())
    }
}

impl std::error::Error for ElsewhereReport {}

impl miette::Diagnostic for ElsewhereReport {
    fn severity(&self) -> Option<miette::Severity> {
        Some(miette::Severity::Advice)
    }

    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        Some(&self.source)
    }

    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        let len = self.source.inner().len();
        let span = Span::new(self.span.start.min(len), self.span.end.min(len));
        Some(Box::new(std::iter::once(
            miette::LabeledSpan::new_primary_with_span(Some(self.label.clone()), span),
        )))
    }
}

/// How to draw diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Unicode art without colour: stable, for files, pipes and snapshots.
    Plain,
    /// Colours for a terminal.
    Colour,
}

/// Renders diagnostics about one source file the way rustc does: code,
/// message, the source lines with labelled spans, and the help line.
///
/// ```
/// use sigmatask::diagnostic::{render, Diagnostic, Style};
/// use sigmatask::span::Span;
/// let source = "task t\nrelease obj9\n";
/// let d = Diagnostic::error("sigmatask::check::unknown_part", "unknown part `obj9`")
///     .with_label(Span::new(15, 19), "not declared");
/// let text = render(&[d], "t.task", source, Style::Plain, 80);
/// assert!(text.contains("sigmatask::check::unknown_part"));
/// assert!(text.contains("not declared"));
/// ```
pub fn render(
    diagnostics: &[Diagnostic],
    source_name: &str,
    source: &str,
    style: Style,
    width: usize,
) -> String {
    let theme = match style {
        Style::Plain => miette::GraphicalTheme::unicode_nocolor(),
        Style::Colour => miette::GraphicalTheme::unicode(),
    };
    let handler = miette::GraphicalReportHandler::new_themed(theme)
        .with_width(width)
        .with_links(false);
    let mut out = String::new();
    let indexed = Indexed::new(source_name, source);
    for diagnostic in diagnostics {
        let bound = Bound {
            diagnostic,
            source: &indexed,
            elsewhere: diagnostic.elsewhere.as_ref().map(|e| ElsewhereReport {
                source: miette::NamedSource::new(&e.name, e.text.clone()),
                span: e.span,
                label: e.label.clone(),
            }),
        };
        if handler.render_report(&mut out, &bound).is_err() {
            // Rendering into a String cannot fail; keep the message anyway.
            out.push_str(&format!("{}: {}\n", diagnostic.code, diagnostic.message));
        }
    }
    out
}
