//! Pictures of runs and campaigns as SVG (plotters; the only module that
//! uses it).
//!
//! - [`run_svg`]: one panel per step and part: the belief's 1σ and 2σ
//!   ellipses in its frame's xy plane (the table plane for a part in the
//!   base), particles as dots, the truth as a red cross when the cell knows
//!   it; for an insertion, the relative position searched: the fitted
//!   region, the path, where the hole was found and where it truly was.
//! - [`campaign_svg`]: the search times of each variant side by side, with
//!   their means and the lower bound.

use crate::campaign::{Summary, TrialRecord};
use crate::exec::{PartRecord, StepRecord, Trace};
use plotters::prelude::*;

/// Points of the ellipse with semi-axes `major`, `minor` (m) at `angle`
/// around `centre` (mm), in mm.
fn outline(centre: (f64, f64), major: f64, minor: f64, angle: f64) -> Vec<(f64, f64)> {
    let (c, s) = (angle.cos(), angle.sin());
    (0..=72)
        .map(|i| {
            let t = i as f64 * std::f64::consts::TAU / 72.0;
            let (u, v) = (major * t.cos(), minor * t.sin());
            (
                centre.0 + (c * u - s * v) * 1e3,
                centre.1 + (s * u + c * v) * 1e3,
            )
        })
        .collect()
}

/// Points of the ellipse `xᵀ S⁻¹ x = k²` around `centre` (mm).
fn ellipse(centre: (f64, f64), cov: &[[f64; 2]; 2], k: f64) -> Vec<(f64, f64)> {
    let (a, b, d) = (cov[0][0], cov[0][1], cov[1][1]);
    let mean = (a + d) / 2.0;
    let spread = (((a - d) / 2.0).powi(2) + b * b).sqrt();
    let (l1, l2) = ((mean + spread).max(0.0), (mean - spread).max(0.0));
    let angle = 0.5 * (2.0 * b).atan2(a - d);
    outline(centre, k * l1.sqrt(), k * l2.sqrt(), angle)
}

/// A panel's contents, in mm relative to its centre.
struct Panel {
    title: String,
    /// Curves: points and whether they are the strong kind.
    curves: Vec<(Vec<(f64, f64)>, RGBColor)>,
    dots: Vec<(f64, f64)>,
    marks: Vec<((f64, f64), RGBColor)>,
}

impl Panel {
    fn extent(&self) -> f64 {
        let mut m: f64 = 0.5;
        for (points, _) in &self.curves {
            for p in points {
                m = m.max(p.0.abs()).max(p.1.abs());
            }
        }
        for p in self.dots.iter().chain(self.marks.iter().map(|(p, _)| p)) {
            m = m.max(p.0.abs()).max(p.1.abs());
        }
        m * 1.1
    }
}

const BELIEF: RGBColor = RGBColor(31, 119, 180);
const WIDE: RGBColor = RGBColor(158, 202, 225);
const TRUTH: RGBColor = RGBColor(214, 39, 40);
const REGION: RGBColor = RGBColor(44, 160, 44);
const PARTICLE: RGBColor = RGBColor(150, 150, 150);

fn belief_panel(step: &StepRecord, name: &str, record: &PartRecord) -> Panel {
    let mean = record.mean.xyz_m;
    let frame = match record.frame {
        crate::exec::Frame::Base => "table",
        crate::exec::Frame::Gripper => "gripper",
    };
    let mut panel = Panel {
        title: format!("{} {}: {name} ({frame}, mm)", step.index + 1, step.verb),
        curves: vec![
            (ellipse((0.0, 0.0), &record.cov_xy, 2.0), WIDE),
            (ellipse((0.0, 0.0), &record.cov_xy, 1.0), BELIEF),
        ],
        dots: Vec::new(),
        marks: Vec::new(),
    };
    if let Some(samples) = &record.samples_xy_m {
        panel.dots = samples
            .iter()
            .map(|p| ((p[0] - mean[0]) * 1e3, (p[1] - mean[1]) * 1e3))
            .collect();
    }
    if let Some(truth) = &record.truth {
        panel.marks.push((
            (
                (truth.xyz_m[0] - mean[0]) * 1e3,
                (truth.xyz_m[1] - mean[1]) * 1e3,
            ),
            TRUTH,
        ));
    }
    panel
}

/// A point of the trace (m) in mm.
fn mm(point: &[f64; 2]) -> (f64, f64) {
    (point[0] * 1e3, point[1] * 1e3)
}

fn search_panel(step: &StepRecord) -> Option<Panel> {
    let d = step.details.insert()?;
    let region = d.region.as_ref()?;
    let region_outline = outline(
        mm(&region.centre_m),
        region.major_m,
        region.minor_m,
        region.angle_rad,
    );
    let path: Vec<(f64, f64)> = d.path_m.as_ref()?.iter().map(mm).collect();
    let mut panel = Panel {
        title: format!(
            "{} insert: offset searched (mm), {} s",
            step.index + 1,
            d.search_time_s
                .map_or_else(|| "—".to_string(), |t| format!("{t:.1}"))
        ),
        curves: vec![(region_outline, REGION), (path, BELIEF)],
        dots: Vec::new(),
        marks: Vec::new(),
    };
    if let Some(found) = &d.found_at_offset_m {
        panel.marks.push((mm(found), BLACK));
    }
    if let Some(truth) = &d.true_offset_m {
        panel.marks.push((mm(truth), TRUTH));
    }
    Some(panel)
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
) -> Result<(), String> {
    let e = panel.extent();
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 13))
        .margin(6)
        .x_label_area_size(22)
        .y_label_area_size(34)
        .build_cartesian_2d(-e..e, -e..e)
        .map_err(|err| err.to_string())?;
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .draw()
        .map_err(|err| err.to_string())?;
    chart
        .draw_series(
            panel
                .dots
                .iter()
                .map(|p| Circle::new(*p, 1, PARTICLE.filled())),
        )
        .map_err(|err| err.to_string())?;
    for (points, colour) in &panel.curves {
        chart
            .draw_series(LineSeries::new(points.iter().copied(), colour))
            .map_err(|err| err.to_string())?;
    }
    for (p, colour) in &panel.marks {
        chart
            .draw_series(std::iter::once(Cross::new(*p, 5, colour.stroke_width(2))))
            .map_err(|err| err.to_string())?;
    }
    Ok(())
}

/// The pictures of a run, as an SVG document.
///
/// ```
/// use sigmatask::cell::scripted::ScriptedCell;
/// use sigmatask::cell::Observation;
/// use nalgebra::{Isometry3, Matrix3};
/// let source = "task t\npart a = box(20 mm, 50 mm, 110 mm)\nlocate a via camera\n";
/// let compiled = sigmatask::compile(source, None);
/// let seen = Observation::Pose { camera_from_part: Isometry3::translation(0.0, 0.0, 1.0), cov_rot: Matrix3::identity() * 1e-6, cov_trans: Matrix3::identity() * 1e-6 };
/// let mut cell = ScriptedCell::new().with_observation("a", seen);
/// let trace = sigmatask::exec::run(compiled.task.as_ref().unwrap(), &compiled.cell, &mut cell, &Default::default()).unwrap();
/// let svg = sigmatask::plot::run_svg(&trace).unwrap();
/// assert!(svg.starts_with("<svg") && svg.contains("1 locate: a"));
/// ```
pub fn run_svg(trace: &Trace) -> Result<String, String> {
    let mut panels = Vec::new();
    for step in &trace.steps {
        if step.verb == "insert"
            && let Some(panel) = search_panel(step)
        {
            panels.push(panel);
        }
        for name in &step.subjects {
            if let Some(record) = step.parts.get(name) {
                panels.push(belief_panel(step, name, record));
            }
        }
    }
    if panels.is_empty() {
        return Err("the run has no belief to draw".to_string());
    }
    let columns = panels.len().min(3);
    let rows = panels.len().div_ceil(columns);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (320 * columns as u32, 320 * rows as u32))
            .into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let areas = root.split_evenly((rows, columns));
        for (area, panel) in areas.iter().zip(&panels) {
            draw_panel(area, panel)?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

/// The search times of a campaign's variants side by side, as an SVG
/// document: each trial a dot (spread sideways so that they do not hide
/// each other), each variant's mean a bar, the mean lower bound a line.
///
/// ```
/// use sigmatask::campaign::{summarize, TrialRecord};
/// let trial = |v: &str, t: f64| TrialRecord { variant: v.into(), seed: 0, succeeded: true, failure: None,
///     search_time_s: Some(t), predicted_s: Some(2.0), lower_bound_s: Some(1.0), sigma_ratio: Some(3.0), cell_time_s: 10.0,
///     fault_step: None, extremes: None };
/// let records = vec![trial("circular", 3.0), trial("elliptical", 1.5)];
/// let svg = sigmatask::plot::campaign_svg(&records, &summarize(&records)).unwrap();
/// assert!(svg.contains("elliptical"));
/// ```
pub fn campaign_svg(records: &[TrialRecord], summaries: &[Summary]) -> Result<String, String> {
    let top = records
        .iter()
        .filter_map(|r| r.search_time_s)
        .chain(summaries.iter().filter_map(|s| s.lower_bound_mean_s))
        .fold(1.0f64, f64::max)
        * 1.1;
    let n = summaries.len().max(1);
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (220 * n as u32 + 120, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let names: Vec<String> = summaries.iter().map(|s| s.variant.clone()).collect();
        let mut chart = ChartBuilder::on(&root)
            .caption("search time per variant (s)", ("sans-serif", 15))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), 0.0f64..top)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-6 && i >= 0.0 {
                    names.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .light_line_style(WHITE)
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, summary) in summaries.iter().enumerate() {
            let x = i as f64;
            let mine = records.iter().filter(|r| r.variant == summary.variant);
            // A deterministic sideways spread (golden-ratio sequence).
            let dots: Vec<(f64, f64)> = mine
                .filter_map(|r| r.search_time_s)
                .enumerate()
                .map(|(k, t)| (x + ((k as f64 * 0.618_034).fract() - 0.5) * 0.5, t))
                .collect();
            chart
                .draw_series(dots.iter().map(|p| Circle::new(*p, 2, BELIEF.filled())))
                .map_err(|e| e.to_string())?;
            if let Some(mean) = summary.search_time_mean_s {
                chart
                    .draw_series(LineSeries::new(
                        [(x - 0.35, mean), (x + 0.35, mean)],
                        BLACK.stroke_width(3),
                    ))
                    .map_err(|e| e.to_string())?;
            }
            if let Some(bound) = summary.lower_bound_mean_s {
                chart
                    .draw_series(LineSeries::new(
                        [(x - 0.4, bound), (x + 0.4, bound)],
                        TRUTH.stroke_width(1),
                    ))
                    .map_err(|e| e.to_string())?;
            }
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}
