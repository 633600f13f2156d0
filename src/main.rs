//! The `sigmatask` command line: a thin shell over the library.

#![forbid(unsafe_code)]

/// Writes to standard output; a closed pipe (`sigmatask run … | head`)
/// ends the program quietly with status 141 (128 + SIGPIPE, as a shell
/// reports a program a broken pipe killed) instead of panicking.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if write!(std::io::stdout(), $($t)*).is_err() {
            std::process::exit(141);
        }
    }};
}

/// [`out!`] with a newline.
macro_rules! outln {
    () => { out!("\n") };
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if writeln!(std::io::stdout(), $($t)*).is_err() {
            std::process::exit(141);
        }
    }};
}

use clap::{Parser, Subcommand};
use rayon::prelude::*;
use sigmatask::cell::CancelToken;
use sigmatask::diagnostic::{self, Diagnostic, Style};
use sigmatask::exec::{ExecConfig, RunOutcome, Trace};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "sigmatask",
    version,
    about = "Robotic assembly under uncertainty"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse and check task files; print every diagnostic.
    ///
    /// Exit status: 0 when every file is clean, 1 when any has errors, 2 when
    /// a file cannot be read.
    Check {
        /// The task files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Run a task in its cell and print the step table and expectations.
    ///
    /// Exit status: 0 when every step and expectation passes, 1 when a step
    /// or an expectation fails, 2 on bad input, 130 when Ctrl-C cancelled
    /// the run (the motion in progress stops; `--json` gets the partial
    /// trace).
    Run {
        /// The task file.
        file: PathBuf,
        /// A cell description to run in, instead of the task's own.
        #[arg(long)]
        cell: Option<PathBuf>,
        /// The seed of every random draw of the run.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Write the whole trace as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Draw the beliefs of every step (and the search) as SVG here.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Fail each cell call with this probability (seeded by `--seed`),
        /// with an error of the kind such a call meets on hardware.
        #[arg(long, value_name = "P")]
        faults: Option<f64>,
    },
    /// Run every task's expectations over seeded runs.
    ///
    /// Prints one line per expectation with its pass count, then
    /// `N passed, M failed`. An expectation passes when it holds in every
    /// run; one with `in P% of runs` (P < 100) passes when the runs show its
    /// rate is at least P: the 95 % Clopper–Pearson interval's lower bound
    /// reaches P. It fails when the upper bound is below P, and is otherwise
    /// OPEN (not passed), with the number of runs that would show it. Exit
    /// status 0 only when every expectation passed.
    Test {
        /// Task files or folders (searched for `*.task`).
        #[arg(default_value = "tests/data/exec")]
        paths: Vec<PathBuf>,
        /// Runs per task.
        #[arg(long, default_value_t = 10)]
        runs: u64,
        /// The seed of the first run; run i uses seed + i.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Hand-eye calibration of a fixed camera from robot/pattern station
    /// pairs (JSON; format in the `calibration` module's documentation):
    /// prints the camera's pose with its covariances as the lines of a cell
    /// description's `[[camera]]` table.
    ///
    /// Exit status: 0 on success, 2 on a file that cannot be read or data
    /// that cannot determine the pose.
    Calibrate {
        /// The pairs file.
        pairs: PathBuf,
        /// Also write the result as JSON here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run a task over many seeded trials, per variant of its options, and
    /// print success, search time, its prediction and the lower bound.
    ///
    /// Every variant runs on the same seeds (trial i uses seed + i), each
    /// trial in its own world: results do not depend on `--jobs`. Exit
    /// status: 0 when every trial of every variant succeeds, 1 otherwise,
    /// 2 on bad input.
    Campaign {
        /// The task file.
        file: PathBuf,
        /// Trials per variant.
        #[arg(long, default_value_t = 20)]
        trials: u64,
        /// An option to vary, `KEY=V1,V2,…` (repeat for a product).
        #[arg(long, value_name = "KEY=V1,V2")]
        vary: Vec<String>,
        /// Worker threads (default: every core).
        #[arg(long)]
        jobs: Option<usize>,
        /// Write one JSON line per trial here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// The seed of the first trial.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// A cell description to run in, instead of the task's own.
        #[arg(long)]
        cell: Option<PathBuf>,
        /// Draw the search times of the variants side by side as SVG here.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Append to `--json`'s file only the trials it lacks (the file must
        /// be of the same task, variants, cell, seeds and faults).
        #[arg(long)]
        resume: bool,
        /// Run only the trials whose index is I mod N (`I/N`, from 0), on
        /// the seeds a single run gives them; merge with `summarize`.
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Fail each cell call with this probability (seeded by each
        /// trial's seed); the summary counts the faults per step.
        #[arg(long, value_name = "P")]
        faults: Option<f64>,
    },
    /// Merge campaign files (shards, resumed runs) and print the table a
    /// single run prints.
    ///
    /// Exit status: 0 when every trial succeeded, 1 otherwise, 2 when the
    /// files cannot be read or are of different campaigns.
    Summarize {
        /// The JSON lines files of `campaign --json`.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Draw the search times of the variants side by side as SVG here.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Print the JSON Schema of a run's trace (`run --json`), generated
    /// from its types: `docs/trace.schema.json` is this output. With
    /// `--protocol`, the schema of every message of the cell protocol
    /// (`docs/cell-protocol.schema.json`).
    Schema {
        /// The cell protocol's messages instead of the trace.
        #[arg(long)]
        protocol: bool,
    },
    /// Serve a cell over the cell protocol (docs/cell-protocol.md), for
    /// `kind = "remote"` cell files: the simulated cell of a description,
    /// or a scripted one.
    ///
    /// The first line on stdout is `listening on HOST:PORT`; each session's
    /// end and its reason go to stderr. One session at a time. Listening
    /// beyond loopback requires a token file. Exit status: 2 on bad input.
    Serve {
        /// The cell description to serve (default: the built-in simulated
        /// cell).
        cell: Option<PathBuf>,
        /// Where to listen, `HOST:PORT` (a port of 0 picks a free one).
        #[arg(long, default_value = "127.0.0.1:7070")]
        listen: String,
        /// A file holding the token clients must present (required beyond
        /// loopback; keep it mode 0600).
        #[arg(long)]
        token_file: Option<PathBuf>,
        /// Every session's world from this seed; without it, each session's
        /// world comes from the seed the client sends (the run's `--seed`),
        /// so runs through the server match runs in-process.
        #[arg(long)]
        seed: Option<u64>,
        /// Answer ground-truth requests (for NEES in the client's traces).
        #[arg(long)]
        truth: bool,
    },
}

/// The exit status of a run Ctrl-C cancelled (128 + SIGINT, as a shell
/// reports it).
const CANCELLED: u8 = 130;

/// The token Ctrl-C cancels: the first Ctrl-C (SIGINT) stops the motion
/// in progress and lets the run end with its partial trace; a second one
/// exits at once.
fn cancel_on_ctrl_c() -> CancelToken {
    let token = CancelToken::new();
    let handler = token.clone();
    match signal_hook::iterator::Signals::new([signal_hook::consts::SIGINT]) {
        Ok(mut signals) => {
            std::thread::spawn(move || {
                for _ in signals.forever() {
                    if handler.is_cancelled() {
                        std::process::exit(i32::from(CANCELLED));
                    }
                    handler.cancel();
                }
            });
        }
        Err(error) => eprintln!("warning: Ctrl-C cannot cancel this run: {error}"),
    }
    token
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let cancel = cancel_on_ctrl_c();
    let code = match cli.command {
        Command::Check { files } => check(&files),
        Command::Run {
            file,
            cell,
            seed,
            json,
            plot,
            faults,
        } => run(
            &file,
            cell.as_deref(),
            seed,
            Outputs {
                json: json.as_deref(),
                plot: plot.as_deref(),
            },
            faults,
            &cancel,
        ),
        Command::Test { paths, runs, seed } => test(&paths, runs, seed, &cancel),
        Command::Calibrate { pairs, out } => calibrate(&pairs, out.as_deref()),
        Command::Campaign {
            file,
            trials,
            vary,
            jobs,
            json,
            seed,
            cell,
            plot,
            resume,
            shard,
            faults,
        } => campaign(&CampaignArgs {
            file: &file,
            trials,
            vary: &vary,
            jobs,
            json: json.as_deref(),
            seed,
            cell: cell.as_deref(),
            plot: plot.as_deref(),
            resume,
            shard: shard.as_deref(),
            faults,
            cancel: &cancel,
        }),
        Command::Summarize { files, plot } => summarize(&files, plot.as_deref()),
        Command::Schema { protocol } => {
            if protocol {
                out!("{}", sigmatask::cell::protocol::json_schema());
            } else {
                out!("{}", Trace::json_schema());
            }
            ExitCode::SUCCESS
        }
        Command::Serve {
            cell,
            listen,
            token_file,
            seed,
            truth,
        } => serve(
            cell.as_deref(),
            &listen,
            token_file.as_deref(),
            seed,
            truth,
            &cancel,
        ),
    };
    if cancel.is_cancelled() {
        eprintln!("cancelled");
        return ExitCode::from(CANCELLED);
    }
    code
}

fn style() -> Style {
    if std::io::stdout().is_terminal() {
        Style::Colour
    } else {
        Style::Plain
    }
}

const WIDTH: usize = 100;

/// Reads, compiles and preflights a task; prints the diagnostics and
/// returns the exit status when it cannot run.
fn prepare(file: &Path, cell: Option<&Path>) -> Result<sigmatask::Compiled, ExitCode> {
    let source = std::fs::read_to_string(file).map_err(|error| {
        eprintln!("error: cannot read {}: {error}", file.display());
        ExitCode::from(2)
    })?;
    let compiled = sigmatask::compile_in(&source, Some(file), cell);
    refuse_unrunnable(&compiled, &file.display().to_string(), &source, None)?;
    Ok(compiled)
}

/// Prints the diagnostics of a task that cannot run (it has errors, or
/// steps this build cannot run), under `header` when given, and returns
/// exit status 2 for it.
fn refuse_unrunnable(
    compiled: &sigmatask::Compiled,
    shown: &str,
    source: &str,
    header: Option<&str>,
) -> Result<(), ExitCode> {
    let diagnostics = compiled.preflight();
    if diagnostics.iter().any(Diagnostic::is_error) {
        if let Some(header) = header {
            outln!("{header}");
        }
        out!(
            "{}",
            diagnostic::render(&diagnostics, shown, source, style(), WIDTH)
        );
        return Err(ExitCode::from(2));
    }
    Ok(())
}

/// One run of a checked task in a cell opened from its description with
/// `seed`; with `faults`, each cell call fails with that probability
/// (seeded by `seed`).
fn run_once(
    compiled: &sigmatask::Compiled,
    seed: u64,
    cancel: &CancelToken,
    faults: Option<f64>,
) -> Result<Trace, String> {
    let cell = sigmatask::cell::open(&compiled.cell, seed).map_err(|e| e.to_string())?;
    let mut cell: Box<dyn sigmatask::Cell> = match faults {
        Some(p) if p > 0.0 => {
            Box::new(sigmatask::cell::faults::FaultInjector::new(cell).random(p, seed))
        }
        _ => cell,
    };
    let config = ExecConfig {
        seed,
        cancel: cancel.clone(),
        ..ExecConfig::default()
    };
    compiled
        .run(&mut cell, &config)
        .map(|done| done.trace)
        .map_err(|e| e.to_string())
}

fn write_svg(path: &Path, svg: Result<String, String>) -> Result<(), ExitCode> {
    let svg = svg.map_err(|message| {
        eprintln!("error: cannot draw {}: {message}", path.display());
        ExitCode::from(2)
    })?;
    write_file(path, svg.as_bytes())
}

/// Where a command writes its results.
#[derive(Clone, Copy, Default)]
struct Outputs<'a> {
    json: Option<&'a Path>,
    plot: Option<&'a Path>,
}

/// A sibling of `path` for writing it: in the same folder, so that the
/// rename is atomic.
fn temporary(path: &Path, purpose: &str) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{purpose}.{}", std::process::id()))
}

/// Checks, before anything moves, that `path` can be written: its folder
/// exists and takes a new file. Exit status 2 otherwise.
fn check_output(path: &Path) -> Result<(), ExitCode> {
    let refuse = |why: String| {
        eprintln!(
            "error: cannot write {}: {why} (checked before anything ran)",
            path.display()
        );
        ExitCode::from(2)
    };
    if path.is_dir() {
        return Err(refuse("it is a folder".to_string()));
    }
    let folder = match path.parent() {
        Some(folder) if !folder.as_os_str().is_empty() => folder,
        _ => Path::new("."),
    };
    if !folder.is_dir() {
        return Err(refuse(format!("there is no folder {}", folder.display())));
    }
    let probe = temporary(path, "check");
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(error) => Err(refuse(error.to_string())),
    }
}

/// Writes a whole file atomically: a temporary file in the same folder,
/// flushed to disk, then renamed over `path`; a process killed meanwhile
/// leaves the old file or the new one, never a torn one.
fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ExitCode> {
    use std::io::Write as _;
    let temporary = temporary(path, "tmp");
    let written = std::fs::File::create(&temporary)
        .and_then(|mut file| {
            file.write_all(bytes)?;
            file.sync_all()
        })
        .and_then(|()| std::fs::rename(&temporary, path));
    written.map_err(|error| {
        let _ = std::fs::remove_file(&temporary);
        eprintln!("error: cannot write {}: {error}", path.display());
        ExitCode::from(2)
    })
}

/// A fault probability in [0, 1].
fn check_faults(faults: Option<f64>) -> Result<(), ExitCode> {
    match faults {
        Some(p) if !(0.0..=1.0).contains(&p) => {
            eprintln!("error: --faults {p}: a probability is between 0 and 1");
            Err(ExitCode::from(2))
        }
        _ => Ok(()),
    }
}

fn run(
    file: &Path,
    cell: Option<&Path>,
    seed: u64,
    outputs: Outputs<'_>,
    faults: Option<f64>,
    cancel: &CancelToken,
) -> ExitCode {
    let Outputs { json, plot } = outputs;
    for path in [json, plot].into_iter().flatten() {
        if let Err(code) = check_output(path) {
            return code;
        }
    }
    if let Err(code) = check_faults(faults) {
        return code;
    }
    let prepared = match prepare(file, cell) {
        Ok(p) => p,
        Err(code) => return code,
    };
    let trace = match run_once(&prepared, seed, cancel, faults) {
        Ok(trace) => trace,
        Err(message) => {
            eprintln!("error: {message}");
            return ExitCode::from(2);
        }
    };
    out!("{}", trace.table());
    if let Some(path) = plot
        && let Err(code) = write_svg(path, sigmatask::plot::run_svg(&trace))
    {
        return code;
    }
    if let Some(path) = json
        && let Err(code) = write_file(path, trace.to_json().as_bytes())
    {
        return code;
    }
    let verdict = match trace.outcome {
        RunOutcome::Succeeded => "succeeded",
        RunOutcome::ExpectationFailed => "an expectation failed",
        RunOutcome::StepFailed => "a step failed",
        RunOutcome::Cancelled => "cancelled",
        _ => "ended",
    };
    outln!(
        "\n{}: {verdict} (seed {seed}, cell {})",
        trace.task,
        trace.cell
    );
    if trace.outcome == RunOutcome::Succeeded {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// Every `*.task` under the paths, sorted.
fn task_files(paths: &[PathBuf]) -> Vec<PathBuf> {
    fn walk(path: &Path, out: &mut Vec<PathBuf>) {
        if path.is_dir() {
            let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
                .map(|d| d.flatten().map(|e| e.path()).collect())
                .unwrap_or_default();
            entries.sort();
            for entry in entries {
                walk(&entry, out);
            }
        } else if path.extension().is_some_and(|e| e == "task") {
            out.push(path.to_path_buf());
        }
    }
    let mut out = Vec::new();
    for path in paths {
        if path.is_file() {
            out.push(path.clone());
        } else {
            walk(path, &mut out);
        }
    }
    out
}

fn test(paths: &[PathBuf], runs: u64, seed: u64, cancel: &CancelToken) -> ExitCode {
    let files = task_files(paths);
    if files.is_empty() {
        eprintln!("error: no task files under {paths:?}");
        return ExitCode::from(2);
    }
    let runs = runs.max(1);
    let (mut passed, mut failed, mut undecided) = (0usize, 0usize, 0usize);
    for file in &files {
        let shown = file.display().to_string();
        let prepared = match prepare(file, None) {
            Ok(p) => p,
            Err(_) => {
                outln!("FAIL  {shown}  does not check or cannot run here");
                failed += 1;
                continue;
            }
        };
        let traces: Vec<Result<Trace, String>> = if one_session_at_a_time(&prepared) {
            (0..runs)
                .map(|i| run_once(&prepared, seed + i, cancel, None))
                .collect()
        } else {
            (0..runs)
                .into_par_iter()
                .map(|i| run_once(&prepared, seed + i, cancel, None))
                .collect()
        };
        let traces: Vec<Trace> = match traces.into_iter().collect() {
            Ok(t) => t,
            Err(message) => {
                outln!("FAIL  {shown}  {message}");
                failed += 1;
                continue;
            }
        };
        let Some(task) = prepared.task.as_ref() else {
            continue;
        };
        if task.expectations.is_empty() {
            let ok = traces
                .iter()
                .filter(|t| t.outcome == RunOutcome::Succeeded)
                .count();
            let pass = ok as u64 == runs;
            outln!(
                "{}  {shown}  every step succeeds   {ok}/{runs} runs",
                if pass { "PASS" } else { "FAIL" }
            );
            if pass { passed += 1 } else { failed += 1 }
        }
        for (i, expectation) in task.expectations.iter().enumerate() {
            let held = traces
                .iter()
                .filter(|t| t.expectations.get(i).is_some_and(|e| e.passed))
                .count() as u64;
            let head = format!("{shown}:{}  {}", expectation.line, expectation.text);
            match expectation.min_pass_rate.filter(|&rate| rate < 1.0) {
                // Every run (no rate, or 100 %): a count, not an estimate.
                None => {
                    let pass = held == runs;
                    outln!(
                        "{}  {head}   {held}/{runs} runs",
                        if pass { "PASS" } else { "FAIL" }
                    );
                    if pass { passed += 1 } else { failed += 1 }
                }
                Some(rate) => {
                    let (lo, hi) = sigmatask::stats::clopper_pearson(held, runs, 0.95);
                    let evidence = format!(
                        "{held}/{runs} runs, rate {:.1}–{:.1}% (95% Clopper–Pearson), needs {:.0}%",
                        lo * 100.0,
                        hi * 100.0,
                        rate * 100.0
                    );
                    match sigmatask::stats::verdict(held, runs, rate, 0.95) {
                        sigmatask::stats::Verdict::Shown => {
                            outln!("PASS  {head}   {evidence}");
                            passed += 1;
                        }
                        sigmatask::stats::Verdict::Refuted => {
                            outln!("FAIL  {head}   {evidence}");
                            failed += 1;
                        }
                        sigmatask::stats::Verdict::Undecided { more_runs } => {
                            let more = more_runs.map_or_else(
                                || "more runs than this can make".to_string(),
                                |m| format!("{} runs, all passing, would show it", runs + m),
                            );
                            outln!("OPEN  {head}   {evidence}: not shown; {more}");
                            undecided += 1;
                        }
                    }
                }
            }
        }
    }
    if undecided > 0 {
        outln!("{passed} passed, {failed} failed, {undecided} not shown by the runs (not passed)");
    } else {
        outln!("{passed} passed, {failed} failed");
    }
    if failed == 0 && undecided == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

fn calibrate(pairs: &Path, out: Option<&Path>) -> ExitCode {
    let text = match std::fs::read_to_string(pairs) {
        Ok(text) => text,
        Err(error) => {
            eprintln!("error: cannot read {}: {error}", pairs.display());
            return ExitCode::from(2);
        }
    };
    let result = match sigmatask::calibration::calibrate_text(&text) {
        Ok(result) => result,
        Err(message) => {
            eprintln!("error: {}: {message}", pairs.display());
            return ExitCode::from(2);
        }
    };
    outln!(
        "# hand-eye calibration from {} pairs ({} iterations, normalised cost {:.2})",
        result.pairs,
        result.iterations,
        result.normalized_cost
    );
    out!("{}", result.toml());
    if let Some(path) = out {
        let json = serde_json::to_string_pretty(&result).unwrap_or_default();
        if let Err(code) = write_file(path, json.as_bytes()) {
            return code;
        }
    }
    ExitCode::SUCCESS
}

struct CampaignArgs<'a> {
    file: &'a Path,
    trials: u64,
    vary: &'a [String],
    jobs: Option<usize>,
    json: Option<&'a Path>,
    seed: u64,
    cell: Option<&'a Path>,
    plot: Option<&'a Path>,
    resume: bool,
    shard: Option<&'a str>,
    faults: Option<f64>,
    cancel: &'a CancelToken,
}

/// `I/N` with `I < N`.
fn parse_shard(spec: &str) -> Result<(u64, u64), ExitCode> {
    let parsed = spec
        .split_once('/')
        .and_then(|(i, n)| Some((i.trim().parse::<u64>().ok()?, n.trim().parse::<u64>().ok()?)));
    match parsed {
        Some((i, n)) if n > 0 && i < n => Ok((i, n)),
        _ => {
            eprintln!("error: --shard {spec}: expected I/N with 0 ≤ I < N (e.g. 0/4)");
            Err(ExitCode::from(2))
        }
    }
}

/// The campaign's variants, each compiled and preflighted.
fn campaign_variants(
    args: &CampaignArgs<'_>,
) -> Result<Vec<(String, sigmatask::Compiled)>, ExitCode> {
    let source = std::fs::read_to_string(args.file).map_err(|error| {
        eprintln!("error: cannot read {}: {error}", args.file.display());
        ExitCode::from(2)
    })?;
    let mut vary = Vec::new();
    for spec in args.vary {
        let Some((key, values)) = spec.split_once('=') else {
            eprintln!("error: `--vary {spec}`: expected KEY=V1,V2");
            return Err(ExitCode::from(2));
        };
        vary.push((
            key.trim().to_string(),
            values
                .split(',')
                .map(|v| v.trim().to_string())
                .filter(|v| !v.is_empty())
                .collect::<Vec<_>>(),
        ));
    }
    let variants = sigmatask::campaign::variants(&source, &vary).map_err(|message| {
        eprintln!("error: {message}");
        ExitCode::from(2)
    })?;
    let shown = args.file.display().to_string();
    let mut prepared = Vec::new();
    for variant in &variants {
        let compiled = sigmatask::compile_in(&variant.source, Some(args.file), args.cell);
        let header = format!("variant {}:", variant.name);
        refuse_unrunnable(&compiled, &shown, &variant.source, Some(&header))?;
        prepared.push((variant.name.clone(), compiled));
    }
    Ok(prepared)
}

/// The header of this campaign's file: what makes two files of one
/// campaign (every variant's source, the cell's facts, the faults).
fn campaign_header(
    args: &CampaignArgs<'_>,
    prepared: &[(String, sigmatask::Compiled)],
    shard: Option<(u64, u64)>,
) -> sigmatask::campaign::Header {
    let mut parts: Vec<String> = Vec::new();
    for (name, compiled) in prepared {
        parts.push(name.clone());
        parts.push(format!("{:?}", compiled.task));
        parts.push(serde_json::to_string(&compiled.cell).unwrap_or_default());
    }
    parts.push(format!("{:?}", args.faults));
    let parts: Vec<&str> = parts.iter().map(String::as_str).collect();
    sigmatask::campaign::Header {
        format: sigmatask::campaign::FORMAT,
        task: args.file.display().to_string(),
        fingerprint: sigmatask::campaign::fingerprint(&parts),
        variants: prepared.iter().map(|(n, _)| n.clone()).collect(),
        cell: prepared
            .first()
            .map(|(_, c)| c.cell.name.clone())
            .unwrap_or_default(),
        seed: args.seed,
        trials: args.trials.max(1),
        faults: args.faults,
        shard,
    }
}

/// Opens the campaign file: a new one with its header, or (resuming) the
/// existing one cut to its complete lines, with the trials it holds.
fn open_runs(
    path: &Path,
    header: &sigmatask::campaign::Header,
    resume: bool,
) -> Result<(std::fs::File, Vec<sigmatask::campaign::TrialRecord>), ExitCode> {
    use std::io::Write as _;
    let fail = |error: String| {
        eprintln!("error: {}: {error}", path.display());
        ExitCode::from(2)
    };
    if resume && path.exists() {
        let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
        let runs = sigmatask::campaign::read_runs(&text).map_err(&fail)?;
        let theirs = &runs.header;
        if theirs.fingerprint != header.fingerprint
            || theirs.seed != header.seed
            || theirs.trials != header.trials
            || theirs.shard != header.shard
        {
            return Err(fail(format!(
                "written for another campaign (fingerprint {}, seed {}, {} trials, shard {:?}); this one is {}, seed {}, {} trials, shard {:?}: same task, variants, cell and faults are needed to resume",
                theirs.fingerprint,
                theirs.seed,
                theirs.trials,
                theirs.shard,
                header.fingerprint,
                header.seed,
                header.trials,
                header.shard
            )));
        }
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .and_then(|file| {
                file.set_len(runs.complete_bytes as u64)?;
                Ok(file)
            })
            .map_err(|e| fail(e.to_string()))?;
        let mut file = file;
        std::io::Seek::seek(&mut file, std::io::SeekFrom::End(0))
            .map_err(|e| fail(e.to_string()))?;
        return Ok((file, runs.trials));
    }
    let line = serde_json::to_string(&sigmatask::campaign::Line::Header {
        header: header.clone(),
    })
    .map_err(|e| fail(e.to_string()))?;
    let mut file = std::fs::File::create(path).map_err(|e| fail(e.to_string()))?;
    file.write_all(format!("{line}\n").as_bytes())
        .and_then(|()| file.flush())
        .map_err(|e| fail(e.to_string()))?;
    Ok((file, Vec::new()))
}

fn campaign(args: &CampaignArgs<'_>) -> ExitCode {
    use std::io::Write as _;
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicBool, Ordering};
    if let Err(code) = check_faults(args.faults) {
        return code;
    }
    for path in [args.plot, args.json.filter(|_| !args.resume)]
        .into_iter()
        .flatten()
    {
        if let Err(code) = check_output(path) {
            return code;
        }
    }
    if args.resume && args.json.is_none() {
        eprintln!("error: --resume needs --json FILE, the file to complete");
        return ExitCode::from(2);
    }
    let shard = match args.shard.map(parse_shard).transpose() {
        Ok(shard) => shard,
        Err(code) => return code,
    };
    let prepared = match campaign_variants(args) {
        Ok(prepared) => prepared,
        Err(code) => return code,
    };
    let header = campaign_header(args, &prepared, shard);
    let (file, earlier) = match args.json {
        Some(path) => match open_runs(path, &header, args.resume) {
            Ok((file, earlier)) => (Some(file), earlier),
            Err(code) => return code,
        },
        None => (None, Vec::new()),
    };
    let done: std::collections::HashSet<(&str, u64)> = earlier
        .iter()
        .map(|r| (r.variant.as_str(), r.seed))
        .collect();
    let trials = header.trials;
    let jobs: Vec<(usize, u64)> = (0..prepared.len())
        .flat_map(|v| (0..trials).map(move |i| (v, i)))
        .enumerate()
        .filter(|(k, _)| shard.is_none_or(|(i, n)| *k as u64 % n == i))
        .map(|(_, job)| job)
        .filter(|&(v, i)| !done.contains(&(prepared[v].0.as_str(), args.seed + i)))
        .collect();
    let bar = indicatif::ProgressBar::new(jobs.len() as u64);
    if !std::io::stderr().is_terminal() {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let file = Mutex::new(file);
    let write_failed = Mutex::new(None::<String>);
    let stop = AtomicBool::new(false);
    let work = || {
        jobs.par_iter()
            .map(|&(v, i)| {
                if args.cancel.is_cancelled() || stop.load(Ordering::SeqCst) {
                    return Ok(None);
                }
                let (name, task) = &prepared[v];
                let trace = run_once(task, args.seed + i, args.cancel, args.faults)?;
                bar.inc(1);
                if trace.outcome == RunOutcome::Cancelled {
                    return Ok(None); // not finished: --resume runs it again
                }
                let record = sigmatask::campaign::TrialRecord::of(name, &trace);
                let mut file = file.lock().unwrap_or_else(|e| e.into_inner());
                if let Some(out) = file.as_mut() {
                    let line = serde_json::to_string(&record).unwrap_or_default() + "\n";
                    if let Err(error) = out.write_all(line.as_bytes()).and_then(|()| out.flush()) {
                        stop.store(true, Ordering::SeqCst);
                        *write_failed.lock().unwrap_or_else(|e| e.into_inner()) =
                            Some(error.to_string());
                        return Ok(None);
                    }
                }
                Ok(Some(record))
            })
            .collect::<Vec<Result<Option<sigmatask::campaign::TrialRecord>, String>>>()
    };
    let workers = if prepared.iter().any(|(_, c)| one_session_at_a_time(c)) {
        Some(1)
    } else {
        args.jobs
    };
    let results = match workers {
        Some(n) => match rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
        {
            Ok(pool) => pool.install(work),
            Err(error) => {
                eprintln!("error: cannot start {n} workers: {error}");
                return ExitCode::from(2);
            }
        },
        None => work(),
    };
    bar.finish_and_clear();
    let mut records = earlier.clone();
    let mut failure = None;
    for result in results {
        match result {
            Ok(Some(record)) => records.push(record),
            Ok(None) => {}
            Err(message) => failure = Some(message),
        }
    }
    if let Some(message) = write_failed.into_inner().unwrap_or_else(|e| e.into_inner()) {
        eprintln!(
            "error: cannot write {}: {message}; the trials before it are in the file",
            args.json
                .map_or_else(String::new, |p| p.display().to_string())
        );
        return ExitCode::from(2);
    }
    if let Some(message) = failure {
        eprintln!("error: {message}");
        return ExitCode::from(2);
    }
    let records = sigmatask::campaign::in_order(records, &header.variants);
    let code = report(&header, &records, args.plot);
    if args.cancel.is_cancelled() {
        let expected = jobs.len() + earlier.len();
        eprintln!(
            "interrupted: {} of {expected} trials finished{}",
            records.len(),
            if args.json.is_some() {
                "; every finished trial is in the file, and `--resume` runs the rest"
            } else {
                ""
            }
        );
    }
    code
}

/// The table of a campaign's trials, as `campaign` and `summarize` print
/// it; exit status 0 when every trial succeeded.
fn report(
    header: &sigmatask::campaign::Header,
    records: &[sigmatask::campaign::TrialRecord],
    plot: Option<&Path>,
) -> ExitCode {
    let summaries = sigmatask::campaign::summarize(records);
    if let Some(path) = plot
        && let Err(code) = write_svg(path, sigmatask::plot::campaign_svg(records, &summaries))
    {
        return code;
    }
    let shard = header
        .shard
        .map(|(i, n)| format!(" (shard {i}/{n})"))
        .unwrap_or_default();
    outln!(
        "{}: {} trials per variant, seeds {}..{}{shard}",
        header.task,
        header.trials,
        header.seed,
        header.seed + header.trials - 1
    );
    out!("{}", sigmatask::campaign::table(&summaries));
    if let Some(p) = header.faults {
        let counts = sigmatask::campaign::faults_by_step(records);
        let faulted: usize = counts.iter().map(|(_, n)| n).sum();
        let list = counts
            .iter()
            .map(|(step, n)| format!("{step} {n}"))
            .collect::<Vec<_>>()
            .join(", ");
        outln!(
            "faults (p = {p} per cell call): {faulted} of {} trials ended by one{}",
            records.len(),
            if list.is_empty() {
                String::new()
            } else {
                format!(": {list}")
            }
        );
    }
    for r in records.iter().filter(|r| !r.succeeded) {
        outln!(
            "failed: {} seed {}: {}",
            r.variant,
            r.seed,
            r.failure.as_deref().unwrap_or("?")
        );
    }
    if records.iter().all(|r| r.succeeded) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// `sigmatask summarize`.
fn summarize(files: &[PathBuf], plot: Option<&Path>) -> ExitCode {
    if let Some(path) = plot
        && let Err(code) = check_output(path)
    {
        return code;
    }
    let mut header: Option<(sigmatask::campaign::Header, &Path)> = None;
    let mut records = Vec::new();
    for file in files {
        let runs = match std::fs::read_to_string(file)
            .map_err(|e| e.to_string())
            .and_then(|text| sigmatask::campaign::read_runs(&text))
        {
            Ok(runs) => runs,
            Err(message) => {
                eprintln!("error: {}: {message}", file.display());
                return ExitCode::from(2);
            }
        };
        match &header {
            None => header = Some((runs.header.clone(), file)),
            Some((first, from)) => {
                if first.fingerprint != runs.header.fingerprint
                    || first.seed != runs.header.seed
                    || first.trials != runs.header.trials
                {
                    eprintln!(
                        "error: {} and {} are of different campaigns (fingerprints {} and {}, seeds {} and {}, {} and {} trials)",
                        from.display(),
                        file.display(),
                        first.fingerprint,
                        runs.header.fingerprint,
                        first.seed,
                        runs.header.seed,
                        first.trials,
                        runs.header.trials
                    );
                    return ExitCode::from(2);
                }
            }
        }
        records.extend(runs.trials);
    }
    let Some((mut header, _)) = header else {
        return ExitCode::from(2);
    };
    header.shard = None;
    let records = sigmatask::campaign::in_order(records, &header.variants);
    let expected = header.trials as usize * header.variants.len();
    if records.len() < expected {
        eprintln!(
            "note: {} of {expected} trials present; the table is of those",
            records.len()
        );
    }
    report(&header, &records, plot)
}

/// A served cell takes one session at a time: its runs go one after
/// another.
fn one_session_at_a_time(compiled: &sigmatask::Compiled) -> bool {
    compiled.cell.kind == sigmatask::cell::CellKind::Remote
}

/// `sigmatask serve`.
fn serve(
    cell: Option<&Path>,
    listen: &str,
    token_file: Option<&Path>,
    seed: Option<u64>,
    truth: bool,
    cancel: &CancelToken,
) -> ExitCode {
    use sigmatask::cell::serve::{ServeOptions, Server};
    use sigmatask::cell::{CellDescription, CellFile, CellKind};
    use std::net::ToSocketAddrs;
    let description = match cell {
        None => CellDescription::builtin(),
        Some(path) => match CellDescription::load_file(path, &path.display().to_string()) {
            Ok(CellFile::Local(description)) => *description,
            Ok(CellFile::Remote(_)) => {
                eprintln!(
                    "error: {} is a remote cell: serve the cell it names where it is served",
                    path.display()
                );
                return ExitCode::from(2);
            }
            Err(error) => {
                eprintln!("error: {error}");
                return ExitCode::from(2);
            }
        },
    };
    if description.kind == CellKind::Hardware {
        eprintln!(
            "error: {} is hardware: serve it with the Python server (python/sigmatask_cell) or your own",
            description.name
        );
        return ExitCode::from(2);
    }
    let addresses: Vec<std::net::SocketAddr> = match listen.to_socket_addrs() {
        Ok(addresses) => addresses.collect(),
        Err(error) => {
            eprintln!("error: --listen {listen}: {error}");
            return ExitCode::from(2);
        }
    };
    let token = match token_file {
        Some(path) => match read_token(path) {
            Ok(token) => token,
            Err(message) => {
                eprintln!("error: {message}");
                return ExitCode::from(2);
            }
        },
        None => String::new(),
    };
    if token.is_empty() && addresses.iter().any(|a| !a.ip().is_loopback()) {
        eprintln!(
            "error: --listen {listen} is beyond loopback: give a --token-file (128 random bits, mode 0600), or tunnel over SSH"
        );
        return ExitCode::from(2);
    }
    let options = ServeOptions {
        token,
        truth,
        control_rate_hz: 1.0 / description.sim.dt_s,
        ..ServeOptions::default()
    };
    let served = description.clone();
    let open = std::sync::Arc::new(move |start: &sigmatask::cell::serve::SessionStart| {
        let seed = seed.or(start.seed).unwrap_or(0);
        sigmatask::cell::open(&served, seed)
            .map(|cell| (cell, served.clone()))
            .map_err(|e| e.to_string())
    });
    let log = std::sync::Arc::new(|message: &str| eprintln!("{message}"));
    let server = match Server::bind(listen, options, open, log) {
        Ok(server) => server,
        Err(error) => {
            eprintln!("error: cannot listen on {listen}: {error}");
            return ExitCode::from(2);
        }
    };
    match server.local_addr() {
        Ok(address) => outln!("listening on {address}"),
        Err(error) => {
            eprintln!("error: {error}");
            return ExitCode::from(2);
        }
    }
    let watched = cancel.clone();
    std::thread::spawn(move || {
        while !watched.is_cancelled() {
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        eprintln!("stopping: Ctrl-C");
        std::process::exit(i32::from(CANCELLED));
    });
    match server.run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error}");
            ExitCode::from(2)
        }
    }
}

/// A token file's content, trimmed; refused when empty, warned about when
/// others may read it.
fn read_token(path: &Path) -> Result<String, String> {
    let token = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read the token file {}: {e}", path.display()))?
        .trim()
        .to_string();
    if token.is_empty() {
        return Err(format!("the token file {} is empty", path.display()));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        if let Ok(meta) = std::fs::metadata(path)
            && meta.permissions().mode() & 0o077 != 0
        {
            eprintln!(
                "warning: the token file {} is readable by others (chmod 600 it)",
                path.display()
            );
        }
    }
    Ok(token)
}

fn check(files: &[PathBuf]) -> ExitCode {
    let style = style();
    let width = WIDTH;
    let (mut errors, mut warnings, mut failed_files, mut unreadable) = (0, 0, 0, 0);
    for file in files {
        let source = match std::fs::read_to_string(file) {
            Ok(source) => source,
            Err(error) => {
                eprintln!("error: cannot read {}: {error}", file.display());
                unreadable += 1;
                continue;
            }
        };
        let compiled = sigmatask::compile(&source, Some(file));
        let name = file.display().to_string();
        out!(
            "{}",
            diagnostic::render(&compiled.diagnostics, &name, &source, style, width)
        );
        let file_errors = compiled.diagnostics.iter().filter(|d| d.is_error()).count();
        errors += file_errors;
        warnings += compiled.diagnostics.len() - file_errors;
        if file_errors > 0 {
            failed_files += 1;
        }
    }
    let checked = files.len() - unreadable;
    let plural = |n: usize, word: &str| format!("{n} {word}{}", if n == 1 { "" } else { "s" });
    outln!(
        "checked {}: {}, {}{}",
        plural(checked, "file"),
        plural(errors, "error"),
        plural(warnings, "warning"),
        if unreadable > 0 {
            format!(", {} unreadable", plural(unreadable, "file"))
        } else {
            String::new()
        }
    );
    if unreadable > 0 {
        ExitCode::from(2)
    } else if failed_files > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
