//! Campaigns: one task over many seeded trials and over variants of its
//! options (`--vary spiral=circular,elliptical`), summarised per variant:
//! success rate, search time, its prediction and the lower bound. Every
//! variant runs on the same seeds, so comparisons are paired.
//!
//! A variant is the task's source with one option set on every statement
//! whose verb takes it, compiled again: the checker validates the value and
//! its unit as it would in a file.

use crate::exec::{RunOutcome, StepOutcome, Trace};
use serde::Serialize;

/// Which verbs take which option.
const OPTIONS: &[(&str, &[&str])] = &[
    ("calibrate", &["pairs"]),
    ("locate", &["samples"]),
    ("grasp", &["particles", "force", "sigma-width"]),
    ("touch", &["touches", "particles"]),
    (
        "insert",
        &[
            "spiral",
            "coverage",
            "pitch",
            "force",
            "speed",
            "timeout",
            "rotate-bound",
        ],
    ),
];

/// One variant of a task.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// `key=value, key=value`, or `as written`.
    pub name: String,
    /// The rewritten source.
    pub source: String,
}

/// The verb of a statement line (after an optional `label:`), if any.
fn verb_of(code: &str) -> Option<&str> {
    let mut words = code.split_whitespace();
    let first = words.next()?;
    if first.ends_with(':') {
        words.next()
    } else if let Some((_, rest)) = first.split_once(':') {
        (!rest.is_empty()).then_some(rest)
    } else {
        Some(first)
    }
}

/// `source` with `key=value` on every statement whose verb takes `key`
/// (replacing the option where it is written, appending it where not).
/// Fails when no statement takes the key.
///
/// ```
/// use sigmatask::campaign::set_option;
/// let source = "task t\npick: grasp a planar particles=100  # note\n";
/// let out = set_option(source, "particles", "500").unwrap();
/// assert_eq!(out, "task t\npick: grasp a planar particles=500  # note\n");
/// assert!(set_option(source, "spiral", "circular").is_err());
/// ```
pub fn set_option(source: &str, key: &str, value: &str) -> Result<String, String> {
    let verbs: Vec<&str> = OPTIONS
        .iter()
        .filter(|(_, keys)| keys.contains(&key))
        .map(|(verb, _)| *verb)
        .collect();
    if verbs.is_empty() {
        return Err(format!("no step takes the option `{key}`"));
    }
    let mut changed = 0;
    let mut out = String::with_capacity(source.len() + 32);
    for line in source.split_inclusive('\n') {
        let (body, newline) = match line.strip_suffix('\n') {
            Some(body) => (body, "\n"),
            None => (line, ""),
        };
        let (code, comment) = match body.find('#') {
            Some(i) => body.split_at(i),
            None => (body, ""),
        };
        if !verb_of(code).is_some_and(|v| verbs.contains(&v)) {
            out.push_str(line);
            continue;
        }
        changed += 1;
        let prefix = format!("{key}=");
        let mut words: Vec<String> = Vec::new();
        let mut skip_unit = false;
        for w in code.split_whitespace() {
            if skip_unit {
                skip_unit = false;
                // `pitch=0.5 mm`: the unit goes with the replaced value.
                if w.chars().all(|c| c.is_alphabetic() || c == '/' || c == '%') {
                    continue;
                }
            }
            if w.starts_with(&prefix) {
                skip_unit = w[prefix.len()..].parse::<f64>().is_ok();
                words.push(format!("{key}={value}"));
            } else {
                words.push(w.to_string());
            }
        }
        let mut statement = words.join(" ");
        if !code.split_whitespace().any(|w| w.starts_with(&prefix)) {
            statement.push_str(&format!(" {key}={value}"));
        }
        let indent: String = code.chars().take_while(|c| c.is_whitespace()).collect();
        let trailing: String = code
            .chars()
            .rev()
            .take_while(|c| c.is_whitespace())
            .collect();
        out.push_str(&indent);
        out.push_str(&statement);
        if !comment.is_empty() {
            out.push_str(if trailing.is_empty() { " " } else { &trailing });
            out.push_str(comment);
        }
        out.push_str(newline);
    }
    if changed == 0 {
        return Err(format!(
            "the task has no `{}` step to set `{key}` on",
            verbs.join("` or `")
        ));
    }
    Ok(out)
}

/// Every combination of the varied options (`key` and its values), in
/// order; without any, the task as written.
///
/// ```
/// use sigmatask::campaign::variants;
/// let source = "task t\ninsert pin a.h onto b.p spiral=circular\n";
/// let vary = vec![("spiral".to_string(), vec!["circular".to_string(), "elliptical".to_string()])];
/// let v = variants(source, &vary).unwrap();
/// assert_eq!(v.len(), 2);
/// assert_eq!(v[1].name, "spiral=elliptical");
/// assert!(v[1].source.contains("spiral=elliptical"));
/// ```
pub fn variants(source: &str, vary: &[(String, Vec<String>)]) -> Result<Vec<Variant>, String> {
    let mut out = vec![Variant {
        name: String::new(),
        source: source.to_string(),
    }];
    for (key, values) in vary {
        if values.is_empty() {
            return Err(format!("`--vary {key}=` names no value"));
        }
        let mut next = Vec::new();
        for variant in &out {
            for value in values {
                let name = if variant.name.is_empty() {
                    format!("{key}={value}")
                } else {
                    format!("{}, {key}={value}", variant.name)
                };
                next.push(Variant {
                    name,
                    source: set_option(&variant.source, key, value)?,
                });
            }
        }
        out = next;
    }
    if out.len() == 1 && out[0].name.is_empty() {
        out[0].name = "as written".to_string();
    }
    Ok(out)
}

/// One trial of a campaign: a JSON line.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialRecord {
    /// The variant's name.
    pub variant: String,
    /// The trial's seed.
    pub seed: u64,
    /// Whether the run succeeded (every step; expectations aside).
    pub succeeded: bool,
    /// The first step that did not succeed and how, if any.
    pub failure: Option<String>,
    /// The last insertion's search time (s), when it found the hole.
    pub search_time_s: Option<f64>,
    /// Its pattern's predicted expected time (s).
    pub predicted_s: Option<f64>,
    /// The lower bound for its belief (s).
    pub lower_bound_s: Option<f64>,
    /// σ1/σ2 of the relative-position belief it searched.
    pub sigma_ratio: Option<f64>,
    /// Cell time of the whole run (s).
    pub cell_time_s: f64,
    /// The verb of the step a cell fault ended, if one did.
    #[serde(default)]
    pub fault_step: Option<String>,
    /// What the cell measured of its motions (largest force, speed, search
    /// excursion), where it measures them.
    #[serde(default)]
    pub extremes: Option<crate::cell::Extremes>,
}

impl TrialRecord {
    /// The record of one trace.
    pub fn of(variant: &str, trace: &Trace) -> TrialRecord {
        let failed = trace.steps.iter().find(|s| !s.outcome.is_ok());
        let step = trace
            .steps
            .iter()
            .rev()
            .find(|s| s.details.insert().is_some());
        let insert = step.and_then(|s| s.details.insert());
        let found = step.is_some_and(|s| s.outcome == StepOutcome::Ok);
        TrialRecord {
            variant: variant.to_string(),
            seed: trace.seed,
            succeeded: trace.outcome != RunOutcome::StepFailed,
            failure: failed.map(|s| format!("line {}: {} ({})", s.line, s.verb, s.outcome.word())),
            search_time_s: insert.and_then(|i| i.search_time_s).filter(|_| found),
            predicted_s: insert.and_then(|i| i.predicted_expected_time_s),
            lower_bound_s: insert.and_then(|i| i.lower_bound_s()),
            sigma_ratio: insert.and_then(|i| i.sigma_ratio),
            cell_time_s: trace.steps.iter().map(|s| s.cell_time_s).sum(),
            fault_step: trace
                .steps
                .iter()
                .find(|s| matches!(s.outcome, StepOutcome::CellFault { .. }))
                .map(|s| s.verb.to_string()),
            extremes: trace.extremes,
        }
    }
}

/// The first line of a campaign's JSON lines: what the trials are of.
/// `--resume` and `summarize` accept only files whose fingerprints agree.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// The format of the file (1).
    pub format: u32,
    /// The task file, as given.
    pub task: String,
    /// A hash of every variant's source, the cell's description and the
    /// fault probability: equal fingerprints, same campaign.
    pub fingerprint: String,
    /// The variants, in order.
    pub variants: Vec<String>,
    /// The cell's name.
    pub cell: String,
    /// The seed of trial 0.
    pub seed: u64,
    /// Trials per variant.
    pub trials: u64,
    /// The probability of an injected fault per cell call.
    pub faults: Option<f64>,
    /// The shard `(index, count)` this file holds, if one.
    pub shard: Option<(u64, u64)>,
}

/// The format [`Header::format`] this build writes and reads.
pub const FORMAT: u32 = 1;

/// One line of a campaign file.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(untagged)]
pub enum Line {
    /// `{"header": {…}}`, the first line.
    Header {
        /// The header.
        header: Header,
    },
    /// A finished trial.
    Trial(TrialRecord),
}

/// FNV-1a (64 bits) of the parts, each ended by a 0 byte: stable across
/// builds and platforms, unlike `std`'s hasher.
///
/// ```
/// use sigmatask::campaign::fingerprint;
/// assert_eq!(fingerprint(&["a", "b"]), fingerprint(&["a", "b"]));
/// assert_ne!(fingerprint(&["ab", ""]), fingerprint(&["a", "b"]));
/// ```
pub fn fingerprint(parts: &[&str]) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for byte in part.bytes().chain(std::iter::once(0)) {
            hash ^= u64::from(byte);
            hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    format!("{hash:016x}")
}

/// A campaign file read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Runs {
    /// Its header.
    pub header: Header,
    /// Its trials, in file order.
    pub trials: Vec<TrialRecord>,
    /// The length of the file's complete lines (bytes): a last line cut off
    /// by a kill ends there.
    pub complete_bytes: usize,
}

/// Reads a campaign file: a header line, then one trial per line. A last
/// line without its newline (a process killed while writing it) is left
/// out; any other unreadable line is an error naming its line.
pub fn read_runs(text: &str) -> Result<Runs, String> {
    let mut header = None;
    let mut trials = Vec::new();
    let mut complete_bytes = 0;
    for (number, line) in text.split_inclusive('\n').enumerate() {
        if !line.ends_with('\n') {
            break;
        }
        complete_bytes += line.len();
        if line.trim().is_empty() {
            continue;
        }
        let parsed: Line = serde_json::from_str(line)
            .map_err(|e| format!("line {}: not a campaign record: {e}", number + 1))?;
        match (parsed, &header) {
            (Line::Header { header: h }, None) if number == 0 => {
                if h.format != FORMAT {
                    return Err(format!(
                        "format {} (this build reads format {FORMAT})",
                        h.format
                    ));
                }
                header = Some(h);
            }
            (Line::Header { .. }, _) => {
                return Err(format!(
                    "line {}: a header after the first line",
                    number + 1
                ));
            }
            (Line::Trial(_), None) => {
                return Err("the first line is not a campaign header".to_string());
            }
            (Line::Trial(trial), Some(_)) => trials.push(trial),
        }
    }
    let header = header.ok_or_else(|| "no campaign header".to_string())?;
    Ok(Runs {
        header,
        trials,
        complete_bytes,
    })
}

/// Puts records in the order a single run writes its table from: variant
/// by variant (in the header's order), seed by seed; a second record of
/// the same trial is dropped.
pub fn in_order(mut records: Vec<TrialRecord>, variants: &[String]) -> Vec<TrialRecord> {
    let rank = |r: &TrialRecord| {
        variants
            .iter()
            .position(|v| *v == r.variant)
            .unwrap_or(usize::MAX)
    };
    records.sort_by_key(|r| (rank(r), r.seed));
    records.dedup_by(|a, b| a.variant == b.variant && a.seed == b.seed);
    records
}

/// How many trials a cell fault ended, per step verb, most first.
pub fn faults_by_step(records: &[TrialRecord]) -> Vec<(String, usize)> {
    let mut counts: Vec<(String, usize)> = Vec::new();
    for step in records.iter().filter_map(|r| r.fault_step.as_ref()) {
        match counts.iter_mut().find(|(s, _)| s == step) {
            Some((_, n)) => *n += 1,
            None => counts.push((step.clone(), 1)),
        }
    }
    counts.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    counts
}

/// A variant's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The variant's name.
    pub variant: String,
    /// Trials run.
    pub trials: usize,
    /// Trials that succeeded.
    pub successes: usize,
    /// Search time over the trials that found the hole: mean and sample σ (s).
    pub search_time_mean_s: Option<f64>,
    /// Sample standard deviation of the search time (s).
    pub search_time_std_s: Option<f64>,
    /// Mean predicted expected time (s).
    pub predicted_mean_s: Option<f64>,
    /// Mean lower bound (s).
    pub lower_bound_mean_s: Option<f64>,
    /// Mean search time over the mean lower bound.
    pub ratio_to_bound: Option<f64>,
    /// Mean σ1/σ2 of the searched beliefs.
    pub sigma_ratio_mean: Option<f64>,
}

fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// Sample standard deviation (n − 1); `None` below two values.
fn std(values: &[f64]) -> Option<f64> {
    let m = mean(values)?;
    (values.len() > 1).then(|| {
        (values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (values.len() - 1) as f64).sqrt()
    })
}

/// The figures of each variant, in the order the variants first appear.
///
/// ```
/// use sigmatask::campaign::{summarize, TrialRecord};
/// let trial = |t: f64| TrialRecord { variant: "v".into(), seed: 0, succeeded: true, failure: None,
///     search_time_s: Some(t), predicted_s: Some(2.0), lower_bound_s: Some(1.0), sigma_ratio: Some(3.0), cell_time_s: 10.0,
///     fault_step: None, extremes: None };
/// let s = &summarize(&[trial(1.0), trial(3.0)])[0];
/// assert_eq!((s.trials, s.successes), (2, 2));
/// assert_eq!(s.search_time_mean_s, Some(2.0));
/// assert!((s.search_time_std_s.unwrap() - 2f64.sqrt()).abs() < 1e-12);
/// assert_eq!(s.ratio_to_bound, Some(2.0));
/// ```
pub fn summarize(records: &[TrialRecord]) -> Vec<Summary> {
    let mut names: Vec<&str> = Vec::new();
    for r in records {
        if !names.contains(&r.variant.as_str()) {
            names.push(&r.variant);
        }
    }
    names
        .iter()
        .map(|name| {
            let mine: Vec<&TrialRecord> = records.iter().filter(|r| r.variant == *name).collect();
            let pick = |f: fn(&TrialRecord) -> Option<f64>| -> Vec<f64> {
                mine.iter().filter_map(|r| f(r)).collect()
            };
            let times = pick(|r| r.search_time_s);
            let bound = mean(&pick(|r| r.lower_bound_s));
            let time = mean(&times);
            Summary {
                variant: name.to_string(),
                trials: mine.len(),
                successes: mine.iter().filter(|r| r.succeeded).count(),
                search_time_mean_s: time,
                search_time_std_s: std(&times),
                predicted_mean_s: mean(&pick(|r| r.predicted_s)),
                lower_bound_mean_s: bound,
                ratio_to_bound: time.zip(bound).map(|(t, b)| t / b),
                sigma_ratio_mean: mean(&pick(|r| r.sigma_ratio)),
            }
        })
        .collect()
}

/// The summary table, one row per variant (its success rate with the 95 %
/// Clopper–Pearson interval), then the paired speed-ups of every variant
/// against the first.
pub fn table(summaries: &[Summary]) -> String {
    let f = |v: Option<f64>, digits: usize| {
        v.map_or_else(|| "—".to_string(), |x| format!("{x:.digits$}"))
    };
    let mut out = format!(
        "{:<28} {:>9} {:>13} {:>16} {:>11} {:>11} {:>9} {:>7}\n",
        "variant", "success", "95% CI", "search s", "predicted", "bound s", "÷ bound", "σ1/σ2"
    );
    for s in summaries {
        let time = match (s.search_time_mean_s, s.search_time_std_s) {
            (Some(m), Some(d)) => format!("{m:.1} ± {d:.1}"),
            (Some(m), None) => format!("{m:.1}"),
            _ => "—".to_string(),
        };
        let (lo, hi) = crate::stats::clopper_pearson(s.successes as u64, s.trials as u64, 0.95);
        out.push_str(&format!(
            "{:<28} {:>9} {:>13} {:>16} {:>11} {:>11} {:>9} {:>7}\n",
            s.variant,
            format!("{}/{}", s.successes, s.trials),
            format!("{:.1}–{:.1}%", lo * 100.0, hi * 100.0),
            time,
            f(s.predicted_mean_s, 1),
            f(s.lower_bound_mean_s, 1),
            f(s.ratio_to_bound, 2),
            f(s.sigma_ratio_mean, 2),
        ));
    }
    if let Some(first) = summaries.first() {
        for s in &summaries[1..] {
            if let (Some(a), Some(b)) = (first.search_time_mean_s, s.search_time_mean_s) {
                out.push_str(&format!(
                    "{} is {:.2}× faster than {} (same seeds)\n",
                    s.variant,
                    a / b,
                    first.variant
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_set_only_where_the_verb_takes_them() {
        let source = "task t\nlocate a via camera\n  insert pin a.h onto b.p spiral=circular   # go\nrelease a\n";
        let out = set_option(source, "spiral", "elliptical").expect("sets");
        assert_eq!(
            out,
            "task t\nlocate a via camera\n  insert pin a.h onto b.p spiral=elliptical   # go\nrelease a\n"
        );
        let with_unit = "task t\ninsert pin a.h onto b.p pitch=0.5 mm force=10 N\n";
        assert_eq!(
            set_option(with_unit, "pitch", "0.6 mm").expect("sets"),
            "task t\ninsert pin a.h onto b.p pitch=0.6 mm force=10 N\n"
        );
        let appended = set_option(source, "samples", "50").expect("sets");
        assert!(appended.contains("locate a via camera samples=50\n"));
        assert!(set_option("task t\n", "spiral", "circular").is_err());
        assert!(set_option(source, "colour", "red").is_err());
    }

    #[test]
    fn variants_are_the_product_of_the_varied_options() {
        let source = "task t\ngrasp a planar\ninsert pin a.h onto b.p\n";
        let vary = vec![
            (
                "spiral".to_string(),
                vec!["circular".into(), "elliptical".into()],
            ),
            ("particles".to_string(), vec!["100".into(), "1000".into()]),
        ];
        let v = variants(source, &vary).expect("variants");
        let names: Vec<&str> = v.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(
            names,
            vec![
                "spiral=circular, particles=100",
                "spiral=circular, particles=1000",
                "spiral=elliptical, particles=100",
                "spiral=elliptical, particles=1000"
            ]
        );
        assert!(v[3].source.contains("grasp a planar particles=1000"));
    }
}
