//! The abstract syntax tree: what the text says, with a byte span on every
//! node, before any name is resolved or any unit converted.
//!
//! The AST is plain data and knows nothing of pest. Units stay as written
//! (`Unit::Millimetre`), so that the checker can report a wrong dimension at
//! the right place; conversion to SI happens in `check/`.

use super::Span;

/// A name as written, with its span.
#[derive(Debug, Clone, PartialEq)]
pub struct Ident {
    /// The name.
    pub name: String,
    /// Where it stands.
    pub span: Span,
}

/// A whole task file: its statements in source order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TaskFile {
    /// Every statement that parsed; statements with syntax errors are absent.
    pub statements: Vec<Statement>,
    /// The statements that did not parse, with what could be read of them,
    /// so that the checker does not report the consequences of their absence.
    pub broken: Vec<BrokenStatement>,
}

/// A statement with a syntax error: its label and first word, if readable.
#[derive(Debug, Clone, PartialEq)]
pub struct BrokenStatement {
    /// The label before the colon, if any.
    pub label: Option<String>,
    /// The statement's first word (`grasp`), if it is a statement word.
    pub verb: Option<String>,
    /// For a broken `part NAME …`: the name, if readable.
    pub part_name: Option<String>,
    /// The whole statement.
    pub span: Span,
}

/// One statement, with its optional label (`pick: grasp obj2 planar`).
#[derive(Debug, Clone, PartialEq)]
pub struct Statement {
    /// The label before the colon, if any.
    pub label: Option<Ident>,
    /// What the statement says.
    pub kind: StatementKind,
    /// The whole statement, label included.
    pub span: Span,
}

/// The statement forms of the language.
#[derive(Debug, Clone, PartialEq)]
pub enum StatementKind {
    /// `task NAME`
    Task {
        /// The task's name.
        name: Ident,
    },
    /// `cell "PATH"`
    Cell {
        /// The path as written (relative to the task file).
        path: String,
        /// The span of the quoted path.
        path_span: Span,
    },
    /// `part NAME = SHAPE(...) [fixed] { FEATURES }`
    Part(PartDecl),
    /// `calibrate CAMERA handeye [OPTIONS]`
    Calibrate {
        /// The camera to calibrate.
        camera: Ident,
        /// `pairs=N`.
        options: Vec<OptionArg>,
    },
    /// `locate PART via CAMERA [OPTIONS]`
    Locate {
        /// The part to locate.
        part: Ident,
        /// The camera that sees it.
        camera: Ident,
        /// `samples=N`.
        options: Vec<OptionArg>,
    },
    /// `grasp PART planar [OPTIONS]`
    Grasp {
        /// The part to grasp.
        part: Ident,
        /// `particles`, `force`, `sigma-width`.
        options: Vec<OptionArg>,
    },
    /// `touch localize PART [OPTIONS]`
    Touch {
        /// The part to touch.
        part: Ident,
        /// `touches`, `particles`.
        options: Vec<OptionArg>,
    },
    /// `insert pin PART.FEATURE onto PART.FEATURE [OPTIONS]`
    InsertPin {
        /// The held part's feature.
        moving: FeatureRef,
        /// The target part's feature.
        target: FeatureRef,
        /// Search options.
        options: Vec<OptionArg>,
    },
    /// `insert pins=N PART onto PART [OPTIONS]`
    InsertPins {
        /// The number of pins, as written.
        count: Quantity,
        /// The held part.
        moving: Ident,
        /// The target part.
        target: Ident,
        /// Search options.
        options: Vec<OptionArg>,
    },
    /// `release PART`
    Release {
        /// The part to let go.
        part: Ident,
    },
    /// `place PART on table [OPTIONS]` or `place PART onto PART [OPTIONS]`
    Place {
        /// The held part.
        part: Ident,
        /// What it is set down on.
        surface: Surface,
        /// Options (`press=`).
        options: Vec<OptionArg>,
    },
    /// `expect …`
    Expect(ExpectDecl),
}

/// What `place` sets a part down on.
#[derive(Debug, Clone, PartialEq)]
pub enum Surface {
    /// `on table`: the cell's table.
    Table {
        /// The span of `on table`.
        span: Span,
    },
    /// `onto PART`: another part's top face.
    Onto(Ident),
}

/// `part NAME = SHAPE(ARGS) [fixed] { FEATURES }`
#[derive(Debug, Clone, PartialEq)]
pub struct PartDecl {
    /// The part's name.
    pub name: Ident,
    /// The shape's name (`box`, `mesh`).
    pub shape: Ident,
    /// The shape's positional arguments: quantities (`box`'s sides) and
    /// strings (`mesh`'s path), in order.
    pub shape_args: Vec<Value>,
    /// The shape's `key=value` arguments (`unit=mm`).
    pub shape_options: Vec<OptionArg>,
    /// The span of `box(…)` or `mesh(…)`.
    pub shape_span: Span,
    /// The span of `fixed`, when present.
    pub fixed: Option<Span>,
    /// The features in the part's block.
    pub features: Vec<FeatureDecl>,
}

/// Pin or hole.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FeatureKind {
    /// A cylindrical pin standing out of the part along its z axis.
    Pin,
    /// A cylindrical hole into the part along its z axis.
    Hole,
}

/// `pin NAME at (X, Y, Z) UNIT OPTIONS` or `hole …`.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureDecl {
    /// Pin or hole.
    pub kind: FeatureKind,
    /// The feature's name.
    pub name: Ident,
    /// Its position in the part's frame.
    pub at: Vector,
    /// `radius`, `length`, `depth`.
    pub options: Vec<OptionArg>,
    /// The whole feature line.
    pub span: Span,
}

/// `PART.FEATURE`
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureRef {
    /// The part.
    pub part: Ident,
    /// The feature.
    pub feature: Ident,
    /// The whole reference.
    pub span: Span,
}

/// A unit as written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(missing_docs)]
pub enum Unit {
    Micrometre,
    Millimetre,
    Centimetre,
    Metre,
    Degree,
    Radian,
    Newton,
    Millisecond,
    Second,
    MillimetrePerSecond,
    MetrePerSecond,
    Percent,
}

impl Unit {
    /// The unit's spelling in the language.
    ///
    /// ```
    /// use sigmatask::syntax::ast::Unit;
    /// assert_eq!(Unit::MillimetrePerSecond.symbol(), "mm/s");
    /// ```
    pub fn symbol(self) -> &'static str {
        match self {
            Unit::Micrometre => "um",
            Unit::Millimetre => "mm",
            Unit::Centimetre => "cm",
            Unit::Metre => "m",
            Unit::Degree => "deg",
            Unit::Radian => "rad",
            Unit::Newton => "N",
            Unit::Millisecond => "ms",
            Unit::Second => "s",
            Unit::MillimetrePerSecond => "mm/s",
            Unit::MetrePerSecond => "m/s",
            Unit::Percent => "%",
        }
    }

    /// Parses a unit's spelling (`µm` is accepted for `um`).
    ///
    /// ```
    /// use sigmatask::syntax::ast::Unit;
    /// assert_eq!(Unit::from_symbol("µm"), Some(Unit::Micrometre));
    /// assert_eq!(Unit::from_symbol("furlong"), None);
    /// ```
    pub fn from_symbol(symbol: &str) -> Option<Unit> {
        Some(match symbol {
            "um" | "µm" => Unit::Micrometre,
            "mm" => Unit::Millimetre,
            "cm" => Unit::Centimetre,
            "m" => Unit::Metre,
            "deg" => Unit::Degree,
            "rad" => Unit::Radian,
            "N" => Unit::Newton,
            "ms" => Unit::Millisecond,
            "s" => Unit::Second,
            "mm/s" => Unit::MillimetrePerSecond,
            "m/s" => Unit::MetrePerSecond,
            "%" => Unit::Percent,
            _ => return None,
        })
    }
}

/// What follows a number: nothing (a count), a unit, or `σ` (a sigma multiple).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Suffix {
    /// A bare number.
    None,
    /// A physical unit or `%`.
    Unit(Unit),
    /// `2σ` or `2sigma`.
    Sigma,
}

/// A number with its suffix, as written.
#[derive(Debug, Clone, PartialEq)]
pub struct Quantity {
    /// The number as parsed (finite unless the text overflowed `f64`).
    pub value: f64,
    /// The number's text, to tell `200` from `200.0` for counts.
    pub text: String,
    /// Unit, sigma mark or nothing.
    pub suffix: Suffix,
    /// The span of the number and its suffix.
    pub span: Span,
}

/// `(X, Y, Z) UNIT`
#[derive(Debug, Clone, PartialEq)]
pub struct Vector {
    /// The components as written.
    pub components: Vec<f64>,
    /// The shared unit, if any.
    pub unit: Option<Unit>,
    /// The whole vector with its unit.
    pub span: Span,
}

/// The value of a `key=value` option.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `10 N`, `2σ`, `200`.
    Quantity(Quantity),
    /// `(0, 0, 55) mm`.
    Vector(Vector),
    /// `elliptical`.
    Word(Ident),
    /// `"text"`.
    Text {
        /// The text between the quotes.
        text: String,
        /// The span with the quotes.
        span: Span,
    },
}

impl Value {
    /// The span of the value.
    pub fn span(&self) -> Span {
        match self {
            Value::Quantity(q) => q.span,
            Value::Vector(v) => v.span,
            Value::Word(w) => w.span,
            Value::Text { span, .. } => *span,
        }
    }
}

/// `key=value`
#[derive(Debug, Clone, PartialEq)]
pub struct OptionArg {
    /// The key.
    pub key: Ident,
    /// The value.
    pub value: Value,
    /// The whole option.
    pub span: Span,
}

/// A step named in an expectation: a label, or a verb standing for the one
/// step with that verb.
#[derive(Debug, Clone, PartialEq)]
pub enum StepRef {
    /// `pick`
    Label(Ident),
    /// `grasp`
    Verb(Ident),
}

impl StepRef {
    /// The reference's text and span.
    pub fn ident(&self) -> &Ident {
        match self {
            StepRef::Label(ident) | StepRef::Verb(ident) => ident,
        }
    }
}

/// `<=`, `<`, `>=`, `>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Comparison {
    /// `<=`
    AtMost,
    /// `<`
    Below,
    /// `>=`
    AtLeast,
    /// `>`
    Above,
}

impl Comparison {
    /// The comparison's spelling.
    pub fn symbol(self) -> &'static str {
        match self {
            Comparison::AtMost => "<=",
            Comparison::Below => "<",
            Comparison::AtLeast => ">=",
            Comparison::Above => ">",
        }
    }
}

/// `sigma(x) <= 1 mm`, as written.
#[derive(Debug, Clone, PartialEq)]
pub struct Predicate {
    /// `sigma` or `shrink`.
    pub function: Ident,
    /// `x`, `rz`, `volume`, …
    pub axis: Ident,
    /// The comparison.
    pub comparison: Comparison,
    /// The span of the comparison operator.
    pub comparison_span: Span,
    /// The bound.
    pub bound: Quantity,
    /// The whole predicate.
    pub span: Span,
}

/// What an expectation tests.
#[derive(Debug, Clone, PartialEq)]
pub enum ExpectKind {
    /// `expect PART [relative to PART] after STEP: PREDICATE`
    Belief {
        /// The part whose belief is tested.
        part: Ident,
        /// `relative to OTHER`: the belief of the part's pose in `OTHER`'s
        /// frame, tested on `OTHER`'s axes.
        relative_to: Option<Ident>,
        /// The step after which it is tested.
        step: StepRef,
        /// The test.
        predicate: Box<Predicate>,
    },
    /// `expect STEP succeeds`
    Succeeds {
        /// The step.
        step: StepRef,
    },
}

/// `expect …  [in P% of runs]`
#[derive(Debug, Clone, PartialEq)]
pub struct ExpectDecl {
    /// What is tested.
    pub kind: ExpectKind,
    /// `in P% of runs`: the pass rate asked for, as written.
    pub rate: Option<Quantity>,
}
