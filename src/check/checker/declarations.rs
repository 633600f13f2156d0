//! The declarations: the header (`task`, `cell`), parts and their
//! features, and step labels.

use super::*;
use crate::check::codes;
use crate::check::options::{self, Kind, Spec};
use crate::check::task::*;
use crate::check::units::{self, Dimension};
use crate::diagnostic::Diagnostic;
use crate::syntax::Span;
use crate::syntax::ast::{self, FeatureKind as AstFeatureKind, StatementKind};
use nalgebra::Vector3;

impl Checker<'_> {
    pub(super) fn header(&mut self, file: &ast::TaskFile) -> (String, Option<String>) {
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

    pub(super) fn part(&mut self, decl: &ast::PartDecl, span: Span) {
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
        let shape = self.shape(decl);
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
            if let Some(f) = self.feature(feature, shape.as_ref().map(|(s, _)| s)) {
                features.push(f);
            }
        }
        let id = self.parts.len();
        self.part_names.insert(decl.name.name.clone(), id);
        let (shape, mesh_file) = shape.unwrap_or((PartShape::Box(Vector3::zeros()), None));
        self.parts.push(Part {
            name: decl.name.name.clone(),
            size: shape.extent(),
            shape,
            mesh_file,
            fixed: decl.fixed.is_some(),
            features,
            span: Span::new(span.start, decl.shape_span.end),
        });
    }

    /// The part's solid and, for a mesh, its file as written.
    pub(super) fn shape(&mut self, decl: &ast::PartDecl) -> Option<(PartShape, Option<String>)> {
        match decl.shape.name.as_str() {
            "box" => self
                .box_shape(decl)
                .map(|size| (PartShape::Box(size), None)),
            "mesh" => self
                .mesh_shape(decl)
                .map(|(shape, path)| (shape, Some(path))),
            _ => {
                let mut d = Diagnostic::error(
                    codes::unknown_shape,
                    format!("unknown shape `{}`", decl.shape.name),
                )
                .with_label(decl.shape.span, "not a shape");
                d = match crate::suggest::closest(&decl.shape.name, &["box", "mesh"]) {
                    Some(best) => d.with_help(format!("did you mean `{best}`? A part is `box(X, Y, Z)` with its three sides, or `mesh(\"PATH\", unit=mm)` from an STL file")),
                    None => d.with_help("a part is `box(X, Y, Z)` with its three sides, or `mesh(\"PATH\", unit=mm)` from an STL file"),
                };
                self.push(d);
                None
            }
        }
    }

    fn box_shape(&mut self, decl: &ast::PartDecl) -> Option<Vector3<f64>> {
        let before = self.diagnostics.len();
        options::read(&decl.shape_options, &[], "`box`", &mut self.diagnostics);
        let quantities: Vec<&ast::Quantity> = decl
            .shape_args
            .iter()
            .filter_map(|a| match a {
                ast::Value::Quantity(q) => Some(q),
                _ => None,
            })
            .collect();
        if decl.shape_args.len() != 3 || quantities.len() != 3 {
            self.push(
                Diagnostic::error(
                    codes::shape_arguments,
                    if quantities.len() == decl.shape_args.len() {
                        format!("`box` takes 3 side lengths, found {}", decl.shape_args.len())
                    } else {
                        "`box` takes 3 side lengths, not a path".to_string()
                    },
                )
                .with_label(decl.shape_span, "here")
                .with_help("write `box(20 mm, 50 mm, 110 mm)`: x, y, z sides; a part from an STL file is `mesh(\"PATH\", unit=mm)`"),
            );
            return None;
        }
        let mut size = Vector3::zeros();
        for (i, arg) in quantities.iter().enumerate() {
            match units::positive_si(arg, Dimension::Length, "a box side") {
                Ok(v) => size[i] = v,
                Err(d) => self.push(d),
            }
        }
        (self.diagnostics.len() == before).then_some(size)
    }

    pub(super) fn feature(
        &mut self,
        decl: &ast::FeatureDecl,
        shape: Option<&PartShape>,
    ) -> Option<Feature> {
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
        let mut outward = position.map(|p| if p.z >= 0.0 { 1.0 } else { -1.0 });
        match (position, shape) {
            (Some(position), Some(PartShape::Box(size))) => {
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
            (Some(position), Some(PartShape::Mesh(mesh))) if self.diagnostics.len() == before => {
                if let (Some(radius), Some(length)) =
                    (options.number("radius"), options.number(length_key))
                {
                    outward = self.feature_on_mesh(mesh, decl, &position, radius, length);
                }
            }
            _ => {}
        }
        if self.diagnostics.len() != before {
            return None;
        }
        Some(Feature {
            name: decl.name.name.clone(),
            kind,
            position_in_part: position?,
            outward: outward?,
            radius: options.number("radius")?,
            length: options.number(length_key)?,
            span: decl.span,
        })
    }

    pub(super) fn position(&mut self, vector: &ast::Vector) -> Option<Vector3<f64>> {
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

    pub(super) fn label(&mut self, statement: &ast::Statement) {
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
}
