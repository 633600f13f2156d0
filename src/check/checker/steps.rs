//! The steps: names resolved, options validated, the belief flow checked
//! against the typestate, geometry proven.

use super::*;
use crate::check::codes;
use crate::check::defaults;
use crate::check::options::{self, Kind, Spec};
use crate::check::task::*;
use crate::check::units::{self, Dimension};
use crate::diagnostic::Diagnostic;
use crate::syntax::Span;
use crate::syntax::ast::{self, StatementKind};

impl Checker<'_> {
    pub(super) fn resolve_part(&mut self, ident: &ast::Ident) -> Option<PartId> {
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

    pub(super) fn resolve_camera(&mut self, ident: &ast::Ident) -> bool {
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

    pub(super) fn step(&mut self, statement: &ast::Statement) {
        let before = self.flow.snapshot();
        let line = self.lines.line_of(statement.span);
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
            StatementKind::Place {
                part,
                surface,
                options,
            } => self.place(part, surface, options),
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
            after: self.flow.snapshot(),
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

    pub(super) fn calibrate(
        &mut self,
        camera: &ast::Ident,
        options: &[ast::OptionArg],
    ) -> Option<StepKind> {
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

    pub(super) fn locate(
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
        if self.flow.of(id) == Belief::Held {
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
        }
        self.flow.measured_in_base(id);
        known_camera.then(|| StepKind::Locate {
            part: id,
            camera: camera.name.clone(),
            samples: options.count("samples", defaults::LOCATE_SAMPLES),
        })
    }

    pub(super) fn needs_located(&mut self, id: PartId, ident: &ast::Ident, verb: &str) {
        if self.flow.of(id) == Belief::None {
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

    pub(super) fn grasp(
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
        match self.flow.holding() {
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
        // The narrowest width of the part's footprint at any height: the
        // box's shorter side, a mesh's narrowest section.
        let shape = &self.parts[id].shape;
        let (lo, hi) = shape.bounds();
        let narrowest = (0..=40)
            .filter_map(|k| {
                shape.narrowest_width(lo.z + (hi.z - lo.z) * (0.0125 + 0.975 * f64::from(k) / 40.0))
            })
            .fold(f64::INFINITY, f64::min);
        if narrowest > self.facts.gripper_max_opening {
            let part_span = self.parts[id].span;
            self.push(
                Diagnostic::error(
                    codes::too_wide_for_gripper,
                    format!(
                        "`{}` is wider than the gripper opens, at every height and on every side",
                        part.name
                    ),
                )
                .with_label(part.span, "cannot be grasped")
                .with_label(
                    part_span,
                    format!(
                        "its narrowest horizontal width is {:.1} mm",
                        narrowest * 1e3
                    ),
                )
                .with_help(format!(
                    "the gripper of {} opens to {:.1} mm",
                    self.facts.name,
                    self.facts.gripper_max_opening * 1e3
                )),
            );
        }
        self.flow.grasped(id, span);
        Some(StepKind::Grasp {
            part: id,
            particles: options.count("particles", defaults::GRASP_PARTICLES),
            force: options.number("force").unwrap_or(defaults::GRASP_FORCE),
            sigma_width: options
                .number("sigma-width")
                .unwrap_or(defaults::GRASP_SIGMA_WIDTH),
        })
    }

    pub(super) fn fixed_part(&self, id: PartId, ident: &ast::Ident, verb: &str) -> Diagnostic {
        Diagnostic::error(
            codes::moves_fixed_part,
            format!("`{verb}` would move `{}`, which is fixed", ident.name),
        )
        .with_label(ident.span, "this part is clamped")
        .with_label(self.parts[id].span, "declared `fixed` here")
        .with_help("a fixed part never moves; remove `fixed` if the robot may move it")
    }

    pub(super) fn touch(
        &mut self,
        part: &ast::Ident,
        options: &[ast::OptionArg],
    ) -> Option<StepKind> {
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
        match self.flow.holding() {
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
        self.flow.measured_in_base(id);
        Some(StepKind::Touch {
            part: id,
            touches: options.count("touches", defaults::TOUCHES),
            particles: options.count("particles", defaults::TOUCH_PARTICLES),
        })
    }

    pub(super) fn search_options(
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
    pub(super) fn insert_flow(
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
        } else if self.flow.holding().map(|(held, _)| held) != Some(moving_id) {
            let mut d = Diagnostic::error(
                codes::not_held,
                format!("`insert` needs `{}` in the gripper", moving_ident.name),
            )
            .with_label(moving_ident.span, "not held");
            d = match self.flow.holding() {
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
        if self.flow.of(target_id) == Belief::None {
            self.needs_located(target_id, target_ident, "insert");
        }
        true
    }

    pub(super) fn insert_pin(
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

    pub(super) fn resolve_feature(
        &mut self,
        part: PartId,
        ident: &ast::Ident,
    ) -> Option<FeatureId> {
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

    pub(super) fn insert_pins(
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

    pub(super) fn release(&mut self, part: &ast::Ident) -> Option<StepKind> {
        let id = self.resolve_part(part)?;
        if !self.flow.released(id) {
            let mut d = Diagnostic::error(
                codes::not_held,
                format!("`release` of `{}`, which is not held", part.name),
            )
            .with_label(part.span, "not in the gripper");
            d = match self.flow.holding() {
                Some((held, grasp_span)) => {
                    let held_name = self.parts[held].name.clone();
                    d.with_label(grasp_span, format!("the gripper holds `{held_name}`"))
                        .with_help(format!("did you mean `release {held_name}`?"))
                }
                None => d.with_help("only a grasped part can be released"),
            };
            self.push(d);
        }
        Some(StepKind::Release { part: id })
    }

    /// `place PART on table` / `place PART onto OTHER`: the part held, the
    /// table stated by the cell, or `OTHER` located, free and not the part.
    /// The regrasp repeats the options of the grasp that took the part.
    pub(super) fn place(
        &mut self,
        part: &ast::Ident,
        surface: &ast::Surface,
        options: &[ast::OptionArg],
    ) -> Option<StepKind> {
        let specs = [Spec {
            key: "press",
            kind: Kind::Positive(Dimension::Force),
        }];
        let options = options::read(options, &specs, "`place`", &mut self.diagnostics);
        let id = self.resolve_part(part);
        let surface = match surface {
            ast::Surface::Table { span } => {
                if !self.facts.has_table {
                    self.push(
                        Diagnostic::error(
                            codes::no_table,
                            format!("{} states no table to place on", self.facts.name),
                        )
                        .with_label(*span, "no known table")
                        .with_help(
                            "state the table in the cell file (`[table]`: `height_m`, `centre_xy_m`, `sigma_height_m`, `sigma_tilt_rad`), or place the part onto a located part",
                        ),
                    );
                    None
                } else {
                    Some(PlaceSurface::Table)
                }
            }
            ast::Surface::Onto(other) => {
                let other_id = self.resolve_part(other);
                match (id, other_id) {
                    (Some(id), Some(other_id)) if id == other_id => {
                        self.push(
                            Diagnostic::error(
                                codes::place_onto_itself,
                                format!("`place` of `{}` onto itself", part.name),
                            )
                            .with_label(other.span, "the same part")
                            .with_help("place the held part on the table or onto another part"),
                        );
                        None
                    }
                    (_, Some(other_id)) => {
                        self.needs_located(other_id, other, "place onto");
                        let target = &self.parts[other_id];
                        let pin = target.features.iter().find(|f| {
                            f.kind == FeatureKind::Pin
                                && f.position_in_part.z >= target.size.z / 2.0 - 1e-9
                        });
                        match pin {
                            Some(pin) => {
                                let d = Diagnostic::error(
                                    codes::place_on_pin,
                                    format!(
                                        "`place` onto `{}`, whose pin `{}` stands out of its top face",
                                        other.name, pin.name
                                    ),
                                )
                                .with_label(other.span, "the part would land on the pin")
                                .with_label(pin.span, "this pin")
                                .with_help(format!(
                                    "insert onto the pin instead (`insert pin {}.… onto {}.{}`), or place on a flat face",
                                    part.name, other.name, pin.name
                                ));
                                self.push(d);
                                None
                            }
                            None => Some(PlaceSurface::Onto(other_id)),
                        }
                    }
                    _ => None,
                }
            }
        };
        let id = id?;
        let grasp = match self.flow.holding() {
            Some((held, grasp_span)) if held == id => self
                .steps
                .iter()
                .find(|s| s.span == grasp_span)
                .map(|s| s.kind.clone()),
            holding => {
                let mut d = Diagnostic::error(
                    codes::not_held,
                    format!("`place` needs `{}` in the gripper", part.name),
                )
                .with_label(part.span, "not held");
                d = match holding {
                    Some((held, grasp_span)) => {
                        let held_name = self.parts[held].name.clone();
                        d.with_label(grasp_span, format!("the gripper holds `{held_name}`"))
                            .with_help(format!("did you mean `place {held_name} …`?"))
                    }
                    None => d.with_help(format!("grasp it first: `grasp {} planar`", part.name)),
                };
                self.push(d);
                return None;
            }
        };
        let (particles, force, sigma_width) = match grasp {
            Some(StepKind::Grasp {
                particles,
                force,
                sigma_width,
                ..
            }) => (particles, force, sigma_width),
            // The grasp had errors (reported): no typed task anyway.
            _ => return None,
        };
        Some(StepKind::Place {
            part: id,
            surface: surface?,
            press: options.number("press").unwrap_or(defaults::PLACE_PRESS),
            particles,
            force,
            sigma_width,
        })
    }
}
