//! The checker proper: one pass over the declarations, one over the steps
//! (names, options, belief typestate, geometry), one over the expectations.
//! Every error is collected; a step with an error still updates the belief
//! flow as it meant to, so that one mistake does not cascade into others.

use super::codes;
use super::options::{self, Kind, Spec};
use super::task::*;
use super::units::{self, Dimension};
use super::{Checked, defaults};
use crate::diagnostic::Diagnostic;
use crate::syntax::Span;
use crate::syntax::ast::{self, FeatureKind as AstFeatureKind, StatementKind};
use nalgebra::Vector3;
use std::collections::HashMap;

/// What the checker knows of a part's belief between steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Belief {
    /// Never located.
    None,
    /// A belief in the robot base.
    InBase,
    /// Held by the gripper; the belief is in the gripper frame.
    Held,
}

/// A step as the expectations see it, whether or not it checked cleanly.
struct Slot {
    label: Option<String>,
    verb: &'static str,
    span: Span,
    before: Vec<Belief>,
    after: Vec<Belief>,
}

struct Checker<'a> {
    source: &'a str,
    facts: &'a CellFacts,
    diagnostics: Vec<Diagnostic>,
    parts: Vec<Part>,
    part_names: HashMap<String, PartId>,
    labels: HashMap<String, Span>,
    beliefs: Vec<Belief>,
    /// The held part and the span of the step that took it.
    holding: Option<(PartId, Span)>,
    steps: Vec<Step>,
    slots: Vec<Slot>,
    /// A step before this point did not parse: its effect on the beliefs is
    /// unknown, so belief-flow errors after it would be guesses and are not
    /// reported.
    flow_unknown: bool,
    broken: &'a [ast::BrokenStatement],
}

pub(super) fn check(file: &ast::TaskFile, source: &str, facts: &CellFacts) -> Checked {
    let mut checker = Checker {
        source,
        facts,
        diagnostics: Vec::new(),
        parts: Vec::new(),
        part_names: HashMap::new(),
        labels: HashMap::new(),
        beliefs: Vec::new(),
        holding: None,
        steps: Vec::new(),
        slots: Vec::new(),
        flow_unknown: false,
        broken: &file.broken,
    };
    let (name, cell) = checker.header(file);
    for statement in &file.statements {
        if let StatementKind::Part(part) = &statement.kind {
            checker.part(part, statement.span);
        }
    }
    checker.beliefs = vec![Belief::None; checker.parts.len()];
    for statement in &file.statements {
        checker.flow_unknown |= file.broken.iter().any(|b| {
            b.span.start < statement.span.start
                && b.verb.as_deref().is_some_and(|v| STEP_WORDS.contains(&v))
        });
        checker.label(statement);
        checker.step(statement);
    }
    let mut expectations = Vec::new();
    for statement in &file.statements {
        if let StatementKind::Expect(expect) = &statement.kind
            && let Some(expectation) = checker.expectation(expect, statement.span)
        {
            expectations.push(expectation);
        }
    }
    let mut diagnostics = checker.diagnostics;
    diagnostics.sort_by_key(|d| d.primary_span().map_or(0, |s| s.start));
    let task = if diagnostics.iter().any(Diagnostic::is_error) {
        None
    } else {
        Some(Task {
            name,
            cell,
            parts: checker.parts,
            steps: checker.steps,
            expectations,
        })
    };
    Checked { task, diagnostics }
}

/// The statement words that start steps.
const STEP_WORDS: &[&str] = &["calibrate", "locate", "grasp", "touch", "insert", "release"];

/// Codes whose errors depend on the belief flow of earlier steps.
const FLOW_CODES: &[&str] = &[
    codes::not_located,
    codes::gripper_busy,
    codes::already_held,
    codes::not_held,
    codes::touch_held,
    codes::locate_held,
    codes::no_belief_after_step,
    codes::no_belief_before_step,
];

impl Checker<'_> {
    fn push(&mut self, diagnostic: Diagnostic) {
        if self.flow_unknown && FLOW_CODES.contains(&diagnostic.code) {
            return;
        }
        self.diagnostics.push(diagnostic);
    }

    // ------------------------------------------------------------ header

    fn header(&mut self, file: &ast::TaskFile) -> (String, Option<String>) {
        let mut name: Option<(String, Span)> = None;
        let mut cell: Option<(String, Span)> = None;
        for (index, statement) in file.statements.iter().enumerate() {
            match &statement.kind {
                StatementKind::Task { name: ident } => {
                    if let Some((_, first)) = &name {
                        let first = *first;
                        self.push(
                            Diagnostic::error(codes::duplicate_task, "a second `task` header")
                                .with_label(statement.span, "second header")
                                .with_label(first, "the task is named here")
                                .with_help("a file holds one task; remove one header"),
                        );
                        continue;
                    }
                    if index != 0 {
                        self.push(
                            Diagnostic::error(
                                codes::task_not_first,
                                "`task` must be the first statement",
                            )
                            .with_label(statement.span, "the header")
                            .with_label(file.statements[0].span, "this comes before it")
                            .with_help("move `task NAME` to the top of the file"),
                        );
                    }
                    name = Some((ident.name.clone(), statement.span));
                }
                StatementKind::Cell { path, .. } => {
                    if let Some((_, first)) = &cell {
                        let first = *first;
                        self.push(
                            Diagnostic::error(codes::duplicate_cell, "a second `cell` statement")
                                .with_label(statement.span, "second cell")
                                .with_label(first, "the cell is named here")
                                .with_help("a task runs in one cell; remove one of them"),
                        );
                        continue;
                    }
                    cell = Some((path.clone(), statement.span));
                }
                _ => {}
            }
        }
        let broken_header = file
            .broken
            .iter()
            .any(|b| b.verb.as_deref() == Some("task"));
        if name.is_none() && !broken_header {
            let at = file.statements.first().map_or(Span::new(0, 0), |s| s.span);
            self.push(
                Diagnostic::error(codes::missing_task, "the file has no `task` header")
                    .with_label(Span::new(at.start, at.start), "expected `task NAME` here")
                    .with_help("start the file with `task NAME`, for example `task single_pin`"),
            );
        }
        (
            name.map(|(n, _)| n).unwrap_or_default(),
            cell.map(|(c, _)| c),
        )
    }

    // ------------------------------------------------------------ parts

    fn part(&mut self, decl: &ast::PartDecl, span: Span) {
        if let Some(&first) = self.part_names.get(&decl.name.name) {
            let first_span = self.parts[first].span;
            self.push(
                Diagnostic::error(
                    codes::duplicate_part,
                    format!("part `{}` is declared twice", decl.name.name),
                )
                .with_label(decl.name.span, "declared again here")
                .with_label(first_span, "first declared here")
                .with_help("give each part its own name"),
            );
            return;
        }
        let size = self.shape(decl);
        let mut features: Vec<Feature> = Vec::new();
        for feature in &decl.features {
            if let Some(first) = features.iter().find(|f| f.name == feature.name.name) {
                let first_span = first.span;
                self.push(
                    Diagnostic::error(
                        codes::duplicate_feature,
                        format!(
                            "part `{}` has two features named `{}`",
                            decl.name.name, feature.name.name
                        ),
                    )
                    .with_label(feature.name.span, "declared again here")
                    .with_label(first_span, "first declared here")
                    .with_help("give each feature of a part its own name"),
                );
                continue;
            }
            if let Some(f) = self.feature(feature, size) {
                features.push(f);
            }
        }
        let id = self.parts.len();
        self.part_names.insert(decl.name.name.clone(), id);
        self.parts.push(Part {
            name: decl.name.name.clone(),
            size: size.unwrap_or_else(Vector3::zeros),
            fixed: decl.fixed.is_some(),
            features,
            span: Span::new(span.start, decl.shape_span.end),
        });
    }

    fn shape(&mut self, decl: &ast::PartDecl) -> Option<Vector3<f64>> {
        if decl.shape.name != "box" {
            self.push(
                Diagnostic::error(
                    codes::unknown_shape,
                    format!("unknown shape `{}`", decl.shape.name),
                )
                .with_label(decl.shape.span, "not a shape")
                .with_help("parts are boxes: `box(X, Y, Z)` with the three side lengths"),
            );
            return None;
        }
        if decl.shape_args.len() != 3 {
            self.push(
                Diagnostic::error(
                    codes::shape_arguments,
                    format!(
                        "`box` takes 3 side lengths, found {}",
                        decl.shape_args.len()
                    ),
                )
                .with_label(decl.shape_span, "here")
                .with_help("write `box(20 mm, 50 mm, 110 mm)`: x, y, z sides"),
            );
            return None;
        }
        let mut size = Vector3::zeros();
        let mut ok = true;
        for (i, arg) in decl.shape_args.iter().enumerate() {
            match units::positive_si(arg, Dimension::Length, "a box side") {
                Ok(v) => size[i] = v,
                Err(d) => {
                    self.push(d);
                    ok = false;
                }
            }
        }
        ok.then_some(size)
    }

    fn feature(&mut self, decl: &ast::FeatureDecl, size: Option<Vector3<f64>>) -> Option<Feature> {
        let (kind, length_key) = match decl.kind {
            AstFeatureKind::Pin => (FeatureKind::Pin, "length"),
            AstFeatureKind::Hole => (FeatureKind::Hole, "depth"),
        };
        let noun = match kind {
            FeatureKind::Pin => "`pin`",
            FeatureKind::Hole => "`hole`",
        };
        let specs = [
            Spec {
                key: "radius",
                kind: Kind::Positive(Dimension::Length),
            },
            Spec {
                key: length_key,
                kind: Kind::Positive(Dimension::Length),
            },
        ];
        let before = self.diagnostics.len();
        let options = options::read(&decl.options, &specs, noun, &mut self.diagnostics);
        let mut missing = Vec::new();
        for key in ["radius", length_key] {
            if options.number(key).is_none() && !decl.options.iter().any(|o| o.key.name == key) {
                missing.push(key);
            }
        }
        if !missing.is_empty() {
            self.push(
                Diagnostic::error(
                    codes::missing_option,
                    format!(
                        "{noun} `{}` needs {}",
                        decl.name.name,
                        missing.join(" and ")
                    ),
                )
                .with_label(decl.span, "declared here")
                .with_help(format!(
                    "add {}",
                    missing
                        .iter()
                        .map(|k| format!("`{k}=4 mm`"))
                        .collect::<Vec<_>>()
                        .join(" and ")
                )),
            );
        }
        let position = self.position(&decl.at);
        if let (Some(position), Some(size)) = (position, size) {
            let half = size / 2.0;
            let tolerance = 1e-9;
            if (0..3).any(|i| position[i].abs() > half[i] + tolerance) {
                self.push(
                    Diagnostic::error(
                        codes::feature_outside_part,
                        format!("{noun} `{}` lies outside its part", decl.name.name),
                    )
                    .with_label(decl.at.span, "outside the box")
                    .with_help(format!(
                        "positions are from the box's centre: each coordinate within ±({:.4}, {:.4}, {:.4}) m",
                        half.x, half.y, half.z
                    )),
                );
            }
        }
        if self.diagnostics.len() != before {
            return None;
        }
        Some(Feature {
            name: decl.name.name.clone(),
            kind,
            position_in_part: position?,
            radius: options.number("radius")?,
            length: options.number(length_key)?,
            span: decl.span,
        })
    }

    fn position(&mut self, vector: &ast::Vector) -> Option<Vector3<f64>> {
        if vector.components.len() != 3 {
            self.push(
                Diagnostic::error(
                    codes::vector_arity,
                    format!(
                        "a position has 3 components, found {}",
                        vector.components.len()
                    ),
                )
                .with_label(vector.span, "here")
                .with_help("write `(x, y, z) mm`"),
            );
            return None;
        }
        let Some(unit) = vector.unit else {
            self.push(
                Diagnostic::error(codes::missing_unit, "a position needs a unit")
                    .with_label(vector.span, "expected a length unit after `)`")
                    .with_help("write the unit once after the vector: `(0, 0, 55) mm`"),
            );
            return None;
        };
        let (dimension, factor) = units::unit_to_si(unit);
        if dimension != Dimension::Length {
            self.push(
                Diagnostic::error(
                    codes::wrong_unit,
                    format!("a position takes a length, not {}", dimension.phrase()),
                )
                .with_label(vector.span, format!("this is {}", dimension.phrase()))
                .with_help("write `(0, 0, 55) mm`"),
            );
            return None;
        }
        if vector.components.iter().any(|c| !c.is_finite()) {
            self.push(
                Diagnostic::error(codes::number_out_of_range, "number too large")
                    .with_label(vector.span, "does not fit a 64-bit float")
                    .with_help("check the digits"),
            );
            return None;
        }
        Some(
            Vector3::new(
                vector.components[0],
                vector.components[1],
                vector.components[2],
            ) * factor,
        )
    }

    // ------------------------------------------------------------ labels

    fn label(&mut self, statement: &ast::Statement) {
        let Some(label) = &statement.label else {
            return;
        };
        let is_step = !matches!(
            statement.kind,
            StatementKind::Task { .. }
                | StatementKind::Cell { .. }
                | StatementKind::Part(_)
                | StatementKind::Expect(_)
        );
        if !is_step {
            self.push(
                Diagnostic::error(
                    codes::label_not_on_step,
                    format!("label `{}` on a statement that is not a step", label.name),
                )
                .with_label(label.span, "label")
                .with_help("labels name steps (calibrate, locate, grasp, touch, insert, release)"),
            );
            return;
        }
        if let Some(first) = self.labels.get(&label.name) {
            let first = *first;
            self.push(
                Diagnostic::error(
                    codes::duplicate_label,
                    format!("label `{}` names two steps", label.name),
                )
                .with_label(label.span, "used again here")
                .with_label(first, "first used here")
                .with_help("give each step its own label"),
            );
            return;
        }
        self.labels.insert(label.name.clone(), label.span);
    }

    // ------------------------------------------------------------ steps

    fn resolve_part(&mut self, ident: &ast::Ident) -> Option<PartId> {
        if let Some(&id) = self.part_names.get(&ident.name) {
            return Some(id);
        }
        if self
            .broken
            .iter()
            .any(|b| b.part_name.as_deref() == Some(ident.name.as_str()))
        {
            // Declared, but the declaration has a syntax error (reported).
            return None;
        }
        let names: Vec<&str> = self.parts.iter().map(|p| p.name.as_str()).collect();
        let mut d = Diagnostic::error(
            codes::unknown_part,
            format!("unknown part `{}`", ident.name),
        )
        .with_label(ident.span, "not declared");
        d = match crate::suggest::closest(&ident.name, &names) {
            Some(best) => d.with_help(format!("did you mean `{best}`?")),
            None => d.with_help(format!(
                "declare it first: `part {} = box(20 mm, 50 mm, 110 mm)`",
                ident.name
            )),
        };
        self.push(d);
        None
    }

    fn resolve_camera(&mut self, ident: &ast::Ident) -> bool {
        if self.facts.cameras.iter().any(|c| c == &ident.name) {
            return true;
        }
        let cameras: Vec<&str> = self.facts.cameras.iter().map(String::as_str).collect();
        let mut d = Diagnostic::error(
            codes::unknown_camera,
            format!("{} has no camera `{}`", self.facts.name, ident.name),
        )
        .with_label(ident.span, "unknown camera");
        d = match crate::suggest::closest(&ident.name, &cameras) {
            Some(best) => d.with_help(format!("did you mean `{best}`?")),
            None if cameras.is_empty() => d.with_help("the cell has no camera"),
            None => d.with_help(format!("its cameras: {}", cameras.join(", "))),
        };
        self.push(d);
        false
    }

    fn step(&mut self, statement: &ast::Statement) {
        let before = self.beliefs.clone();
        let line = statement.span.line_in(self.source);
        let span = statement.span;
        let kind = match &statement.kind {
            StatementKind::Calibrate { camera, options } => self.calibrate(camera, options),
            StatementKind::Locate {
                part,
                camera,
                options,
            } => self.locate(part, camera, options),
            StatementKind::Grasp { part, options } => self.grasp(part, options, span),
            StatementKind::Touch { part, options } => self.touch(part, options),
            StatementKind::InsertPin {
                moving,
                target,
                options,
            } => self.insert_pin(moving, target, options),
            StatementKind::InsertPins {
                count,
                moving,
                target,
                options,
            } => self.insert_pins(count, moving, target, options),
            StatementKind::Release { part } => self.release(part),
            StatementKind::Task { .. }
            | StatementKind::Cell { .. }
            | StatementKind::Part(_)
            | StatementKind::Expect(_) => return,
        };
        let verb = step_verb(&statement.kind);
        let label = statement.label.as_ref().map(|l| l.name.clone());
        self.slots.push(Slot {
            label: label.clone(),
            verb,
            span,
            before,
            after: self.beliefs.clone(),
        });
        if let Some(kind) = kind {
            let text = self.source[span.start..span.end]
                .split('#')
                .next()
                .unwrap_or("")
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ");
            self.steps.push(Step {
                label,
                kind,
                line,
                span,
                text,
            });
        }
    }

    fn calibrate(&mut self, camera: &ast::Ident, options: &[ast::OptionArg]) -> Option<StepKind> {
        let specs = [Spec {
            key: "pairs",
            kind: Kind::Count { min: 3, max: 1000 },
        }];
        let options = options::read(options, &specs, "`calibrate`", &mut self.diagnostics);
        let known = self.resolve_camera(camera);
        known.then(|| StepKind::Calibrate {
            camera: camera.name.clone(),
            pairs: options.count("pairs", defaults::CALIBRATION_PAIRS),
        })
    }

    fn locate(
        &mut self,
        part: &ast::Ident,
        camera: &ast::Ident,
        options: &[ast::OptionArg],
    ) -> Option<StepKind> {
        let specs = [Spec {
            key: "samples",
            kind: Kind::Count {
                min: 10,
                max: 100_000,
            },
        }];
        let options = options::read(options, &specs, "`locate`", &mut self.diagnostics);
        let id = self.resolve_part(part);
        let known_camera = self.resolve_camera(camera);
        let id = id?;
        if self.beliefs[id] == Belief::Held {
            self.push(
                Diagnostic::error(
                    codes::locate_held,
                    format!("`locate` of `{}`, which the gripper holds", part.name),
                )
                .with_label(part.span, "held")
                .with_help(format!(
                    "release `{}` before locating it with the camera",
                    part.name
                )),
            );
        } else {
            self.beliefs[id] = Belief::InBase;
        }
        known_camera.then(|| StepKind::Locate {
            part: id,
            camera: camera.name.clone(),
            samples: options.count("samples", defaults::LOCATE_SAMPLES),
        })
    }

    fn needs_located(&mut self, id: PartId, ident: &ast::Ident, verb: &str) {
        if self.beliefs[id] == Belief::None {
            self.push(
                Diagnostic::error(
                    codes::not_located,
                    format!("`{verb}` of `{}`, which was never located", ident.name),
                )
                .with_label(ident.span, "no belief about this part yet")
                .with_help(format!(
                    "locate it first: `locate {} via camera`",
                    ident.name
                )),
            );
        }
    }

    fn grasp(
        &mut self,
        part: &ast::Ident,
        options: &[ast::OptionArg],
        span: Span,
    ) -> Option<StepKind> {
        let specs = [
            Spec {
                key: "particles",
                kind: Kind::Count {
                    min: 100,
                    max: 1_000_000,
                },
            },
            Spec {
                key: "force",
                kind: Kind::Positive(Dimension::Force),
            },
            Spec {
                key: "sigma-width",
                kind: Kind::Positive(Dimension::Length),
            },
        ];
        let options = options::read(options, &specs, "`grasp`", &mut self.diagnostics);
        let id = self.resolve_part(part)?;
        if self.parts[id].fixed {
            self.push(self.fixed_part(id, part, "grasp"));
        }
        self.needs_located(id, part, "grasp");
        match self.holding {
            Some((held, _)) if held == id => {
                self.push(
                    Diagnostic::error(
                        codes::already_held,
                        format!("`{}` is already held", part.name),
                    )
                    .with_label(part.span, "held since an earlier grasp")
                    .with_help("release it before grasping it again"),
                );
            }
            Some((held, grasp_span)) => {
                let held_name = self.parts[held].name.clone();
                self.push(
                    Diagnostic::error(
                        codes::gripper_busy,
                        format!(
                            "`grasp` of `{}` while the gripper holds `{held_name}`",
                            part.name
                        ),
                    )
                    .with_label(part.span, "the gripper is not free")
                    .with_label(grasp_span, format!("`{held_name}` is grasped here"))
                    .with_help(format!(
                        "the gripper holds one part at a time: `release {held_name}` first"
                    )),
                );
            }
            None => {}
        }
        let size = self.parts[id].size;
        let narrowest = size.x.min(size.y);
        if narrowest > self.facts.gripper_max_opening {
            let part_span = self.parts[id].span;
            self.push(
                Diagnostic::error(
                    codes::too_wide_for_gripper,
                    format!(
                        "`{}` is wider than the gripper opens on every horizontal side",
                        part.name
                    ),
                )
                .with_label(part.span, "cannot be grasped")
                .with_label(
                    part_span,
                    format!("its narrowest horizontal side is {:.1} mm", narrowest * 1e3),
                )
                .with_help(format!(
                    "the gripper of {} opens to {:.1} mm",
                    self.facts.name,
                    self.facts.gripper_max_opening * 1e3
                )),
            );
        }
        self.beliefs[id] = Belief::Held;
        if self.holding.is_none() {
            self.holding = Some((id, span));
        }
        Some(StepKind::Grasp {
            part: id,
            particles: options.count("particles", defaults::GRASP_PARTICLES),
            force: options.number("force").unwrap_or(defaults::GRASP_FORCE),
            sigma_width: options
                .number("sigma-width")
                .unwrap_or(defaults::GRASP_SIGMA_WIDTH),
        })
    }

    fn fixed_part(&self, id: PartId, ident: &ast::Ident, verb: &str) -> Diagnostic {
        Diagnostic::error(
            codes::moves_fixed_part,
            format!("`{verb}` would move `{}`, which is fixed", ident.name),
        )
        .with_label(ident.span, "this part is clamped")
        .with_label(self.parts[id].span, "declared `fixed` here")
        .with_help("a fixed part never moves; remove `fixed` if the robot may move it")
    }

    fn touch(&mut self, part: &ast::Ident, options: &[ast::OptionArg]) -> Option<StepKind> {
        let specs = [
            Spec {
                key: "touches",
                kind: Kind::Count { min: 3, max: 100 },
            },
            Spec {
                key: "particles",
                kind: Kind::Count {
                    min: 100,
                    max: 1_000_000,
                },
            },
        ];
        let options = options::read(options, &specs, "`touch localize`", &mut self.diagnostics);
        let id = self.resolve_part(part)?;
        self.needs_located(id, part, "touch localize");
        match self.holding {
            Some((held, _)) if held == id => self.push(
                Diagnostic::error(
                    codes::touch_held,
                    format!(
                        "`touch localize` of `{}`, which the gripper holds",
                        part.name
                    ),
                )
                .with_label(part.span, "held")
                .with_help(
                    "the end-effector is the probe: release the part and touch it on the table",
                ),
            ),
            Some((held, grasp_span)) => {
                let held_name = self.parts[held].name.clone();
                self.push(
                    Diagnostic::error(
                        codes::gripper_busy,
                        format!("`touch localize` while the gripper holds `{held_name}`"),
                    )
                    .with_label(part.span, "needs an empty gripper")
                    .with_label(grasp_span, format!("`{held_name}` is grasped here"))
                    .with_help(format!(
                        "the end-effector is the probe: `release {held_name}` first"
                    )),
                );
            }
            None => {}
        }
        if self.beliefs[id] != Belief::Held {
            self.beliefs[id] = Belief::InBase;
        }
        Some(StepKind::Touch {
            part: id,
            touches: options.count("touches", defaults::TOUCHES),
            particles: options.count("particles", defaults::TOUCH_PARTICLES),
        })
    }

    fn search_options(
        &mut self,
        options: &[ast::OptionArg],
        with_pins: bool,
    ) -> (SearchOptions, Option<f64>, Option<Span>) {
        let mut specs = vec![
            Spec {
                key: "spiral",
                kind: Kind::Word(&["circular", "elliptical"]),
            },
            Spec {
                key: "coverage",
                kind: Kind::Sigma { max: 10.0 },
            },
            Spec {
                key: "pitch",
                kind: Kind::Positive(Dimension::Length),
            },
            Spec {
                key: "force",
                kind: Kind::Positive(Dimension::Force),
            },
            Spec {
                key: "speed",
                kind: Kind::Positive(Dimension::Speed),
            },
            Spec {
                key: "timeout",
                kind: Kind::Positive(Dimension::Time),
            },
            Spec {
                key: "rotate-bound",
                kind: Kind::Sigma { max: 10.0 },
            },
        ];
        if !with_pins {
            // `rotate-bound` is accepted here only to say why it is wrong.
            specs.retain(|s| s.key != "rotate-bound");
            specs.push(Spec {
                key: "rotate-bound",
                kind: Kind::Sigma { max: 10.0 },
            });
        }
        let read = options::read(options, &specs, "`insert`", &mut self.diagnostics);
        let search = SearchOptions {
            spiral: match read.word("spiral") {
                Some("circular") => Spiral::Circular,
                _ => Spiral::Elliptical,
            },
            coverage_sigma: read.number("coverage").unwrap_or(defaults::COVERAGE_SIGMA),
            pitch: read.number("pitch"),
            force: read.number("force").unwrap_or(defaults::INSERT_FORCE),
            speed: read.number("speed").unwrap_or(defaults::INSERT_SPEED),
            timeout: read.number("timeout").unwrap_or(defaults::INSERT_TIMEOUT),
        };
        (
            search,
            read.number("rotate-bound"),
            read.span("rotate-bound"),
        )
    }

    /// The belief flow of an insertion: the moving part held, the target
    /// located and free.
    fn insert_flow(
        &mut self,
        moving: (PartId, &ast::Ident),
        target: (PartId, &ast::Ident),
    ) -> bool {
        let (moving_id, moving_ident) = moving;
        let (target_id, target_ident) = target;
        if moving_id == target_id {
            self.push(
                Diagnostic::error(
                    codes::insert_same_part,
                    format!("`insert` of `{}` onto itself", moving_ident.name),
                )
                .with_label(target_ident.span, "the same part")
                .with_help("insert the held part onto another part"),
            );
            return false;
        }
        if self.parts[moving_id].fixed {
            self.push(self.fixed_part(moving_id, moving_ident, "insert"));
        } else if self.holding.map(|(held, _)| held) != Some(moving_id) {
            let mut d = Diagnostic::error(
                codes::not_held,
                format!("`insert` needs `{}` in the gripper", moving_ident.name),
            )
            .with_label(moving_ident.span, "not held");
            d = match self.holding {
                Some((held, grasp_span)) => {
                    let held_name = self.parts[held].name.clone();
                    d.with_label(grasp_span, format!("the gripper holds `{held_name}`"))
                        .with_help(format!(
                            "the held part goes first: `insert … {held_name}.… onto {}.…`",
                            moving_ident.name
                        ))
                }
                None => d.with_help(format!(
                    "grasp it first: `grasp {} planar`",
                    moving_ident.name
                )),
            };
            self.push(d);
        }
        if self.beliefs[target_id] == Belief::None {
            self.needs_located(target_id, target_ident, "insert");
        }
        true
    }

    fn insert_pin(
        &mut self,
        moving: &ast::FeatureRef,
        target: &ast::FeatureRef,
        options: &[ast::OptionArg],
    ) -> Option<StepKind> {
        let (search, rotate_bound, rotate_span) = self.search_options(options, false);
        if let Some(at) = rotate_span.filter(|_| rotate_bound.is_some()) {
            self.push(rotate_bound_single(at));
        }
        let moving_id = self.resolve_part(&moving.part);
        let target_id = self.resolve_part(&target.part);
        let moving_feature = moving_id.and_then(|id| self.resolve_feature(id, &moving.feature));
        let target_feature = target_id.and_then(|id| self.resolve_feature(id, &target.feature));
        let (moving_id, target_id) = (moving_id?, target_id?);
        if !self.insert_flow((moving_id, &moving.part), (target_id, &target.part)) {
            return None;
        }
        let (mf, tf) = (moving_feature?, target_feature?);
        let (m, t) = (
            self.parts[moving_id].features[mf].clone(),
            self.parts[target_id].features[tf].clone(),
        );
        match (m.kind, t.kind) {
            (FeatureKind::Hole, FeatureKind::Hole) => {
                self.push(
                    Diagnostic::error(codes::hole_onto_hole, "`insert pin` of a hole onto a hole")
                        .with_label(target.span, "a hole")
                        .with_label(moving.span, "also a hole")
                        .with_help("a hole goes onto a pin: name a pin of the target"),
                );
                return None;
            }
            (FeatureKind::Pin, FeatureKind::Pin) => {
                self.push(
                    Diagnostic::error(codes::pin_onto_pin, "`insert pin` of a pin onto a pin")
                        .with_label(target.span, "a pin")
                        .with_label(moving.span, "also a pin")
                        .with_help("a pin goes into a hole: name a hole of the target"),
                );
                return None;
            }
            _ => {}
        }
        let (hole, pin) = if m.kind == FeatureKind::Hole {
            (&m, &t)
        } else {
            (&t, &m)
        };
        if hole.radius <= pin.radius {
            let (hole_span, pin_span) = (hole.span, pin.span);
            self.push(
                Diagnostic::error(
                    codes::no_clearance,
                    format!(
                        "hole `{}` (radius {:.2} mm) is not wider than pin `{}` (radius {:.2} mm)",
                        hole.name,
                        hole.radius * 1e3,
                        pin.name,
                        pin.radius * 1e3
                    ),
                )
                .with_label(moving.span, "cannot go in")
                .with_label(hole_span, "the hole")
                .with_label(pin_span, "the pin")
                .with_help("the hole's radius must exceed the pin's: the difference is the clearance the search relies on"),
            );
            return None;
        }
        Some(StepKind::Insert(Insert {
            moving: moving_id,
            target: target_id,
            pairs: vec![FeaturePair {
                moving: mf,
                target: tf,
            }],
            search,
            rotate_bound_sigma: defaults::ROTATE_BOUND_SIGMA,
        }))
    }

    fn resolve_feature(&mut self, part: PartId, ident: &ast::Ident) -> Option<FeatureId> {
        let features = &self.parts[part].features;
        if let Some(id) = features.iter().position(|f| f.name == ident.name) {
            return Some(id);
        }
        let names: Vec<&str> = features.iter().map(|f| f.name.as_str()).collect();
        let part_name = self.parts[part].name.clone();
        let part_span = self.parts[part].span;
        let mut d = Diagnostic::error(
            codes::unknown_feature,
            format!("part `{part_name}` has no feature `{}`", ident.name),
        )
        .with_label(ident.span, "unknown feature")
        .with_label(part_span, format!("`{part_name}` is declared here"));
        d = match crate::suggest::closest(&ident.name, &names) {
            Some(best) => d.with_help(format!("did you mean `{best}`?")),
            None if names.is_empty() => d.with_help(format!("`{part_name}` has no features")),
            None => d.with_help(format!("its features: {}", names.join(", "))),
        };
        self.push(d);
        None
    }

    fn insert_pins(
        &mut self,
        count: &ast::Quantity,
        moving: &ast::Ident,
        target: &ast::Ident,
        options: &[ast::OptionArg],
    ) -> Option<StepKind> {
        let pins = match units::count(count, 1, 4, "pins") {
            Ok(n) => Some(n),
            Err(d) => {
                self.push(d);
                None
            }
        };
        let (search, rotate_bound, rotate_span) = self.search_options(options, true);
        if pins == Some(1)
            && let Some(at) = rotate_span
        {
            self.push(rotate_bound_single(at));
        }
        let moving_id = self.resolve_part(moving);
        let target_id = self.resolve_part(target);
        let (moving_id, target_id) = (moving_id?, target_id?);
        if !self.insert_flow((moving_id, moving), (target_id, target)) {
            return None;
        }
        let pins = pins?;
        let Some(pairs) = match_features(&self.parts[moving_id], &self.parts[target_id], pins)
        else {
            let describe = |p: &Part| {
                let list: Vec<String> = p
                    .features
                    .iter()
                    .map(|f| {
                        format!(
                            "{} {}",
                            match f.kind {
                                FeatureKind::Pin => "pin",
                                FeatureKind::Hole => "hole",
                            },
                            f.name
                        )
                    })
                    .collect();
                if list.is_empty() {
                    "no features".to_string()
                } else {
                    list.join(", ")
                }
            };
            let help = format!(
                "`{}` has {}; `{}` has {}: each hole needs a narrower pin, and the spacings must agree within the clearance",
                moving.name,
                describe(&self.parts[moving_id]),
                target.name,
                describe(&self.parts[target_id])
            );
            self.push(
                Diagnostic::error(
                    codes::no_matching_features,
                    format!(
                        "`{}` and `{}` have no {pins} matching pin/hole pairs",
                        moving.name, target.name
                    ),
                )
                .with_label(count.span, format!("{pins} pairs asked for"))
                .with_help(help),
            );
            return None;
        };
        let rotate_bound_sigma = rotate_bound.unwrap_or(defaults::ROTATE_BOUND_SIGMA);
        Some(StepKind::Insert(Insert {
            moving: moving_id,
            target: target_id,
            pairs,
            search,
            rotate_bound_sigma,
        }))
    }

    fn release(&mut self, part: &ast::Ident) -> Option<StepKind> {
        let id = self.resolve_part(part)?;
        match self.holding {
            Some((held, _)) if held == id => {
                self.holding = None;
                self.beliefs[id] = Belief::InBase;
            }
            other => {
                let mut d = Diagnostic::error(
                    codes::not_held,
                    format!("`release` of `{}`, which is not held", part.name),
                )
                .with_label(part.span, "not in the gripper");
                d = match other {
                    Some((held, grasp_span)) => {
                        let held_name = self.parts[held].name.clone();
                        d.with_label(grasp_span, format!("the gripper holds `{held_name}`"))
                            .with_help(format!("did you mean `release {held_name}`?"))
                    }
                    None => d.with_help("only a grasped part can be released"),
                };
                self.push(d);
            }
        }
        Some(StepKind::Release { part: id })
    }

    // ------------------------------------------------------------ expectations

    fn resolve_step(&mut self, step: &ast::StepRef) -> Option<usize> {
        match step {
            ast::StepRef::Label(ident) => {
                if let Some(index) = self
                    .slots
                    .iter()
                    .position(|s| s.label.as_deref() == Some(ident.name.as_str()))
                {
                    return Some(index);
                }
                if self
                    .broken
                    .iter()
                    .any(|b| b.label.as_deref() == Some(ident.name.as_str()))
                {
                    // The step exists but did not parse; its error is reported.
                    return None;
                }
                let labels: Vec<&str> = self
                    .slots
                    .iter()
                    .filter_map(|s| s.label.as_deref())
                    .collect();
                let mut d = Diagnostic::error(
                    codes::unknown_step,
                    format!("no step is labelled `{}`", ident.name),
                )
                .with_label(ident.span, "unknown step");
                d = match crate::suggest::closest(&ident.name, &labels) {
                    Some(best) => d.with_help(format!("did you mean `{best}`?")),
                    None => d.with_help(format!(
                        "label a step with `{}: grasp …`, or name it by its verb",
                        ident.name
                    )),
                };
                self.push(d);
                None
            }
            ast::StepRef::Verb(ident) => {
                if self
                    .broken
                    .iter()
                    .any(|b| b.verb.as_deref() == Some(ident.name.as_str()))
                {
                    // A step with this verb did not parse: which step is meant is unknown.
                    return None;
                }
                let matching: Vec<usize> = self
                    .slots
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| s.verb == ident.name)
                    .map(|(i, _)| i)
                    .collect();
                match matching.as_slice() {
                    [one] => Some(*one),
                    [] => {
                        self.push(
                            Diagnostic::error(
                                codes::unknown_step,
                                format!("the task has no `{}` step", ident.name),
                            )
                            .with_label(ident.span, "no such step")
                            .with_help("name a step the task has, by its label or its verb"),
                        );
                        None
                    }
                    many => {
                        let mut d = Diagnostic::error(
                            codes::ambiguous_step,
                            format!(
                                "`{}` is ambiguous: the task has {} `{}` steps",
                                ident.name,
                                many.len(),
                                ident.name
                            ),
                        )
                        .with_label(ident.span, "which one?");
                        for &index in many {
                            let span = self.slots[index].span;
                            d = d.with_label(span, format!("a `{}` step", ident.name));
                        }
                        d = d.with_help(format!(
                            "label the step you mean (`pick: {} …`) and name the label",
                            ident.name
                        ));
                        self.push(d);
                        None
                    }
                }
            }
        }
    }

    fn expectation(&mut self, expect: &ast::ExpectDecl, span: Span) -> Option<Expectation> {
        let text = self.source[span.start..span.end].trim().to_string();
        let line = span.line_in(self.source);
        let min_pass_rate = match &expect.rate {
            None => None,
            Some(q) => match units::percent(q, "the pass rate") {
                Ok(r) => Some(r),
                Err(d) => {
                    self.push(d);
                    None
                }
            },
        };
        let kind = match &expect.kind {
            ast::ExpectKind::Succeeds { step } => {
                let step = self.resolve_step(step)?;
                self.step_id_of_slot(step)
                    .map(|step| ExpectationKind::Succeeds { step })
            }
            ast::ExpectKind::Belief {
                part,
                step,
                predicate,
            } => self.belief_expectation(part, step, predicate),
        }?;
        if expect.rate.is_some() && min_pass_rate.is_none() {
            return None;
        }
        Some(Expectation {
            text,
            line,
            kind,
            min_pass_rate,
        })
    }

    /// The index in `steps` of a slot's step: slots and steps differ when a
    /// step had errors (then there is no typed task anyway).
    fn step_id_of_slot(&self, slot: usize) -> Option<StepId> {
        let span = self.slots[slot].span;
        self.steps.iter().position(|s| s.span == span)
    }

    fn belief_expectation(
        &mut self,
        part: &ast::Ident,
        step: &ast::StepRef,
        predicate: &ast::Predicate,
    ) -> Option<ExpectationKind> {
        let part_id = self.resolve_part(part);
        let slot = self.resolve_step(step);
        let measure = self.measure(predicate);
        // A shrink's bound is a percentage whatever the axis: check it even
        // when the axis is wrong, so both mistakes are reported at once.
        let bound = match measure {
            Some(m) => self.bound(m, predicate),
            None if predicate.function.name == "shrink" => {
                self.bound(Measure::ShrinkVolume, predicate)
            }
            None => None,
        };
        let (part_id, slot, measure, bound) = (part_id?, slot?, measure?, bound?);
        let step_name = step.ident().name.clone();
        if self.slots[slot].after[part_id] == Belief::None {
            let step_span = self.slots[slot].span;
            self.push(
                Diagnostic::error(
                    codes::no_belief_after_step,
                    format!(
                        "`{}` has no belief after `{step_name}`: it is not located by then",
                        part.name
                    ),
                )
                .with_label(part.span, "no belief to test")
                .with_label(step_span, "the step")
                .with_help(format!(
                    "name a step after `locate {} …`, or locate it earlier",
                    part.name
                )),
            );
            return None;
        }
        if !matches!(measure, Measure::Sigma(_)) && self.slots[slot].before[part_id] == Belief::None
        {
            let step_span = self.slots[slot].span;
            self.push(
                Diagnostic::error(
                    codes::no_belief_before_step,
                    format!(
                        "`shrink` over `{step_name}` needs a belief about `{}` before it",
                        part.name
                    ),
                )
                .with_label(predicate.span, "nothing to compare with")
                .with_label(step_span, "the part is first located by this step")
                .with_help(
                    "a shrink compares σ after a step with σ before it; use `sigma(…) <= …` here",
                ),
            );
            return None;
        }
        let comparison = match predicate.comparison {
            ast::Comparison::AtMost => Comparison::AtMost,
            ast::Comparison::Below => Comparison::Below,
            ast::Comparison::AtLeast => Comparison::AtLeast,
            ast::Comparison::Above => Comparison::Above,
        };
        let step = self.step_id_of_slot(slot)?;
        Some(ExpectationKind::Belief {
            part: part_id,
            step,
            measure,
            comparison,
            bound,
        })
    }

    fn measure(&mut self, predicate: &ast::Predicate) -> Option<Measure> {
        let function = predicate.function.name.as_str();
        if function != "sigma" && function != "shrink" {
            let mut d = Diagnostic::error(
                codes::unknown_function,
                format!("unknown predicate `{function}`"),
            )
            .with_label(predicate.function.span, "not a predicate");
            d = match crate::suggest::closest(function, &["sigma", "shrink"]) {
                Some(best) => d.with_help(format!("did you mean `{best}`?")),
                None => d.with_help("a predicate is `sigma(AXIS) <= Q` or `shrink(AXIS) >= P%`"),
            };
            self.push(d);
            return None;
        }
        let axis_name = predicate.axis.name.as_str();
        if axis_name == "volume" {
            if function == "shrink" {
                return Some(Measure::ShrinkVolume);
            }
            self.push(
                Diagnostic::error(
                    codes::volume_needs_shrink,
                    "`sigma(volume)` is not a measure",
                )
                .with_label(predicate.axis.span, "volume is measured as a shrink")
                .with_help("write `shrink(volume) >= 50%`, or name an axis: x y z rx ry rz"),
            );
            return None;
        }
        let Some(axis) = Axis::ALL.into_iter().find(|a| a.name() == axis_name) else {
            let mut names: Vec<&str> = Axis::ALL.iter().map(|a| a.name()).collect();
            if function == "shrink" {
                names.push("volume");
            }
            let mut d =
                Diagnostic::error(codes::unknown_axis, format!("unknown axis `{axis_name}`"))
                    .with_label(predicate.axis.span, "not an axis");
            d = match crate::suggest::closest(axis_name, &names) {
                Some(best) => d.with_help(format!("did you mean `{best}`?")),
                None => d.with_help(format!(
                    "axes are in the part's own frame: {}",
                    names.join(" ")
                )),
            };
            self.push(d);
            return None;
        };
        Some(if function == "sigma" {
            Measure::Sigma(axis)
        } else {
            Measure::Shrink(axis)
        })
    }

    fn bound(&mut self, measure: Measure, predicate: &ast::Predicate) -> Option<f64> {
        let result = match measure {
            Measure::Sigma(axis) => {
                let dimension = if axis.is_rotation() {
                    Dimension::Angle
                } else {
                    Dimension::Length
                };
                units::to_si(
                    &predicate.bound,
                    dimension,
                    &format!("`sigma({})`", axis.name()),
                )
            }
            Measure::Shrink(_) | Measure::ShrinkVolume => {
                units::percent(&predicate.bound, "a shrink")
            }
        };
        match result {
            Ok(v) => Some(v),
            Err(d) => {
                self.push(d);
                None
            }
        }
    }
}

fn rotate_bound_single(at: Span) -> Diagnostic {
    Diagnostic::error(
        codes::rotate_bound_single_pin,
        "`rotate-bound` with a single pin",
    )
    .with_label(at, "nothing to rotate to")
    .with_help("`rotate-bound` searches the rotation about the first pin for the second: use it with `insert pins=2 …`")
}

fn step_verb(kind: &StatementKind) -> &'static str {
    match kind {
        StatementKind::Calibrate { .. } => "calibrate",
        StatementKind::Locate { .. } => "locate",
        StatementKind::Grasp { .. } => "grasp",
        StatementKind::Touch { .. } => "touch",
        StatementKind::InsertPin { .. } | StatementKind::InsertPins { .. } => "insert",
        StatementKind::Release { .. } => "release",
        _ => "",
    }
}

/// Finds `count` pairs (held feature, target feature) of a hole and a
/// narrower pin whose spacings in the parts' xy planes agree within the
/// smallest clearance of the pairs. Pairs are tried in declaration order, so
/// `h1 → p1, h2 → p2` wins over a crossed assignment when both fit.
fn match_features(moving: &Part, target: &Part, count: usize) -> Option<Vec<FeaturePair>> {
    let fits = |m: &Feature, t: &Feature| -> Option<f64> {
        let (hole, pin) = match (m.kind, t.kind) {
            (FeatureKind::Hole, FeatureKind::Pin) => (m, t),
            (FeatureKind::Pin, FeatureKind::Hole) => (t, m),
            _ => return None,
        };
        (hole.radius > pin.radius).then_some(hole.radius - pin.radius)
    };
    fn search(
        moving: &Part,
        target: &Part,
        count: usize,
        chosen: &mut Vec<(FeaturePair, f64)>,
        fits: &dyn Fn(&Feature, &Feature) -> Option<f64>,
    ) -> bool {
        if chosen.len() == count {
            return true;
        }
        for (mi, m) in moving.features.iter().enumerate() {
            if chosen.iter().any(|(p, _)| p.moving == mi) {
                continue;
            }
            for (ti, t) in target.features.iter().enumerate() {
                if chosen.iter().any(|(p, _)| p.target == ti) {
                    continue;
                }
                let Some(clearance) = fits(m, t) else {
                    continue;
                };
                let spacing_ok = chosen.iter().all(|(p, c)| {
                    let dm = (moving.features[p.moving].position_in_part - m.position_in_part).xy();
                    let dt = (target.features[p.target].position_in_part - t.position_in_part).xy();
                    (dm.norm() - dt.norm()).abs() <= clearance.min(*c)
                });
                if !spacing_ok {
                    continue;
                }
                chosen.push((
                    FeaturePair {
                        moving: mi,
                        target: ti,
                    },
                    clearance,
                ));
                if search(moving, target, count, chosen, fits) {
                    return true;
                }
                chosen.pop();
            }
        }
        false
    }
    let mut chosen = Vec::new();
    search(moving, target, count, &mut chosen, &fits)
        .then(|| chosen.into_iter().map(|(p, _)| p).collect())
}
