//! `mesh("PATH", unit=UNIT)` parts: the file proved to be an STL of a
//! closed, consistently oriented solid of plausible size, and every
//! declared hole and pin seat found on it geometrically. The bytes come
//! from the caller ([`crate::check::Files`]); nothing here reads a file.

use super::*;
use crate::check::codes;
use crate::check::options::{self, Kind, Spec};
use crate::check::task::PartShape;
use crate::diagnostic::Diagnostic;
use crate::geometry::features::{self, HoleFinding, PinFinding};
use crate::geometry::mesh::{Mesh, MeshError};
use crate::geometry::stl;
use crate::syntax::Span;
use crate::syntax::ast::{self, Value};
use nalgebra::Vector3;
use std::sync::Arc;

/// The units a mesh file may be in, and their size in metres.
const UNITS: [(&str, f64); 4] = [("um", 1e-6), ("mm", 1e-3), ("cm", 1e-2), ("m", 1.0)];

/// A part's largest side must lie in this range (m) to be plausible.
const PLAUSIBLE: (f64, f64) = (1e-3, 2.0);

impl Checker<'_> {
    /// The mesh of a `mesh(…)` part and its path, or `None` with the
    /// diagnostics said.
    pub(super) fn mesh_shape(&mut self, decl: &ast::PartDecl) -> Option<(PartShape, String)> {
        let unit_words: &'static [&'static str] = &["um", "mm", "cm", "m"];
        let specs = [Spec {
            key: "unit",
            kind: Kind::Word(unit_words),
        }];
        let before = self.diagnostics.len();
        let options = options::read(&decl.shape_options, &specs, "`mesh`", &mut self.diagnostics);
        let path = match decl.shape_args.as_slice() {
            [Value::Text { text, span }] => Some((text.clone(), *span)),
            _ => {
                self.push(
                    Diagnostic::error(
                        codes::shape_arguments,
                        format!(
                            "`mesh` takes the path of an STL file, found {} argument{}",
                            decl.shape_args.len(),
                            if decl.shape_args.len() == 1 { "" } else { "s" }
                        ),
                    )
                    .with_label(decl.shape_span, "here")
                    .with_help("write `mesh(\"parts/bracket.stl\", unit=mm)`: the path is relative to the task file"),
                );
                None
            }
        };
        let unit = options.word("unit").map(str::to_string);
        if unit.is_none() && !decl.shape_options.iter().any(|o| o.key.name == "unit") {
            self.push(
                Diagnostic::error(
                    codes::mesh_unit_missing,
                    "`mesh` needs the unit its file is in",
                )
                .with_label(decl.shape_span, "no `unit=`")
                .with_help("STL files have no units: add `unit=mm` (or `um`, `cm`, `m`), the unit the file's numbers are in"),
            );
        }
        if self.diagnostics.len() != before {
            return None;
        }
        let ((path, path_span), unit) = (path?, unit?);
        let scale = UNITS.iter().find(|(u, _)| *u == unit)?.1;
        let bytes = match self.files.get(&path) {
            Some(Ok(bytes)) => bytes.clone(),
            Some(Err(reason)) => {
                self.push(
                    Diagnostic::error(codes::mesh_file, format!("cannot read `{path}`: {reason}"))
                        .with_label(path_span, "this file")
                        .with_help("the path is relative to the task file"),
                );
                return None;
            }
            None => {
                self.push(
                    Diagnostic::error(codes::mesh_file, format!("`{path}` was not read"))
                        .with_label(path_span, "this file")
                        .with_help("check the task with `sigmatask::compile`, which reads the files a task names"),
                );
                return None;
            }
        };
        let facets = match stl::parse(&bytes) {
            Ok(facets) => facets,
            Err(error) => {
                self.push(
                    Diagnostic::error(
                        codes::mesh_file_invalid,
                        format!("`{path}` is not an STL file: {error}"),
                    )
                    .with_label(path_span, "this file")
                    .with_help("export the part as binary or ASCII STL"),
                );
                return None;
            }
        };
        let mesh = match Mesh::from_facets(&facets, scale) {
            Ok(mesh) => mesh,
            Err(error) => {
                self.push(solid_error(&path, path_span, &error));
                return None;
            }
        };
        let (lo, hi) = mesh.bounds();
        let largest = (hi - lo).max();
        if !(PLAUSIBLE.0..=PLAUSIBLE.1).contains(&largest) {
            // The unit that would make the part's largest side 5 mm to 1 m.
            let better = UNITS
                .iter()
                .find(|(_, s)| (5e-3..=1.0).contains(&(largest / scale * s)))
                .map(|(u, s)| {
                    format!(
                        "; if the file is in {u}, write `unit={u}` ({:.1} mm)",
                        largest / scale * s * 1e3
                    )
                })
                .unwrap_or_default();
            self.push(
                Diagnostic::error(
                    codes::mesh_implausible_size,
                    format!(
                        "at `unit={unit}` the part is {} across",
                        length_text(largest)
                    ),
                )
                .with_label(path_span, "this mesh")
                .with_help(format!(
                    "a part's largest side must lie between 1 mm and 2 m{better}"
                )),
            );
            return None;
        }
        Some((PartShape::Mesh(Arc::new(mesh)), path))
    }

    /// Finds a declared feature on its mesh: a hole's bore, a pin's seat.
    /// Returns the feature's outward direction along z, or `None` with the
    /// diagnostic said.
    pub(super) fn feature_on_mesh(
        &mut self,
        mesh: &Mesh,
        decl: &ast::FeatureDecl,
        position: &Vector3<f64>,
        radius: f64,
        length: f64,
    ) -> Option<f64> {
        let name = &decl.name.name;
        match decl.kind {
            ast::FeatureKind::Hole => match features::find_hole(mesh, position, radius, length) {
                HoleFinding::Found { outward, .. } => Some(outward),
                HoleFinding::NoFace => {
                    self.push(
                        Diagnostic::error(
                            codes::hole_not_in_mesh,
                            format!("hole `{name}` is not in the mesh: its mouth is not on a face"),
                        )
                        .with_label(decl.at.span, "no face normal to z around this point")
                        .with_help("a hole's position is the centre of its mouth on a face normal to the part's z, in the file's frame"),
                    );
                    None
                }
                HoleFinding::Blocked { clear, .. } => {
                    let what = if clear < features::depth_tolerance(length) {
                        "the mesh has no bore there".to_string()
                    } else {
                        format!(
                            "its axis runs into material {} from the mouth, short of the declared {}",
                            length_text(clear),
                            length_text(length)
                        )
                    };
                    self.push(
                        Diagnostic::error(
                            codes::hole_not_in_mesh,
                            format!("hole `{name}` is not in the mesh: {what}"),
                        )
                        .with_label(decl.at.span, "cast along z from here")
                        .with_help("declare the hole where the model has its bore, or add the bore to the model"),
                    );
                    None
                }
                HoleFinding::Radius { measured, .. } => {
                    self.push(
                        Diagnostic::error(
                            codes::hole_differs_from_mesh,
                            format!(
                                "hole `{name}` is declared with radius {}, the mesh's bore has {}",
                                length_text(radius),
                                if (measured.1 - measured.0) < features::radius_tolerance(radius) {
                                    length_text(measured.0)
                                } else {
                                    format!(
                                        "its wall {} to {} from the axis",
                                        length_text(measured.0),
                                        length_text(measured.1)
                                    )
                                }
                            ),
                        )
                        .with_label(decl.span, "declared here")
                        .with_help(format!(
                            "the declared radius must match the model's within {}",
                            length_text(features::radius_tolerance(radius))
                        )),
                    );
                    None
                }
                HoleFinding::Depth { measured, .. } => {
                    self.push(
                        Diagnostic::error(
                            codes::hole_differs_from_mesh,
                            format!(
                                "hole `{name}` is declared {} deep, the mesh's bore is {}",
                                length_text(length),
                                length_text(measured)
                            ),
                        )
                        .with_label(decl.span, "declared here")
                        .with_help(format!(
                            "the declared depth must match the model's within {}",
                            length_text(features::depth_tolerance(length))
                        )),
                    );
                    None
                }
            },
            ast::FeatureKind::Pin => match features::find_pin_seat(mesh, position, radius) {
                PinFinding::OnFace { outward } => Some(outward),
                PinFinding::OffSurface { distance } => {
                    self.push(
                        Diagnostic::error(
                            codes::pin_off_surface,
                            format!("pin `{name}` does not sit on the mesh's surface"),
                        )
                        .with_label(
                            decl.at.span,
                            format!("the nearest surface is {} away", length_text(distance)),
                        )
                        .with_help("a pin's position is the centre of its base, on a face normal to the part's z, in the file's frame; its whole base must lie on that face"),
                    );
                    None
                }
            },
        }
    }
}

fn solid_error(path: &str, span: Span, error: &MeshError) -> Diagnostic {
    match error {
        MeshError::NotSolid(t) if t.open_edges > 0 || t.nonmanifold_edges > 0 => {
            let mut what = Vec::new();
            if t.open_edges > 0 {
                what.push(format!("{} open edge{}", t.open_edges, plural(t.open_edges)));
            }
            if t.nonmanifold_edges > 0 {
                what.push(format!(
                    "{} edge{} shared by more than two faces",
                    t.nonmanifold_edges,
                    plural(t.nonmanifold_edges)
                ));
            }
            Diagnostic::error(
                codes::mesh_not_closed,
                format!("the mesh of `{path}` is not closed: {}", what.join(" and ")),
            )
            .with_label(span, "this mesh")
            .with_help("a part must be a closed solid: close its surface in CAD or with a mesh repair tool, and export it again")
        }
        MeshError::NotSolid(t) => Diagnostic::error(
            codes::mesh_not_oriented,
            format!(
                "the mesh of `{path}` is not consistently oriented: {} edge{} run the same way in both their faces",
                t.flipped_edges,
                plural(t.flipped_edges)
            ),
        )
        .with_label(span, "this mesh")
        .with_help("some faces are flipped: re-orient the normals outward in CAD or a mesh tool, and export it again"),
        MeshError::InsideOut { .. } => Diagnostic::error(
            codes::mesh_not_oriented,
            format!("the mesh of `{path}` is inside out: every face points inward"),
        )
        .with_label(span, "this mesh")
        .with_help("flip all the faces (their corners run clockwise seen from outside), and export it again"),
        MeshError::OutOfRange => Diagnostic::error(
            codes::mesh_implausible_size,
            format!("the mesh of `{path}` reaches farther than a kilometre from its origin"),
        )
        .with_label(span, "this mesh")
        .with_help("check the file's unit and its origin: a part's frame is the file's own"),
        MeshError::Flat => Diagnostic::error(
            codes::mesh_not_closed,
            format!("the mesh of `{path}` encloses no volume"),
        )
        .with_label(span, "this mesh")
        .with_help("a part must be a closed solid with a volume"),
    }
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}

/// A length for a diagnostic, in the unit that reads best.
fn length_text(metres: f64) -> String {
    let a = metres.abs();
    if a < 1e-3 {
        format!("{:.1} µm", metres * 1e6)
    } else if a < 1.0 {
        format!("{:.2} mm", metres * 1e3)
    } else {
        format!("{metres:.3} m")
    }
}
