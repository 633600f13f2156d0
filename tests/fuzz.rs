//! Fuzzing on stable Rust: a grammar-aware mutational loop over every input
//! a user or a peer hands us, checking that none panics and none takes
//! more than a second.
//!
//! Targets: task files (parse, check, render the diagnostics), cell files,
//! calibration pairs files, campaign files read back (`summarize`,
//! `--resume`), the server's side of the cell protocol (each line through
//! the same parsing, safety layer and execution as a session) and the
//! client's (replies, welcomes and their facts).
//!
//! Seeds: the shipped tasks and cell files, every check fixture, and
//! `tests/data/fuzz/corpus/`. Mutations: bytes, tokens from a per-target
//! dictionary (keywords, units, extreme numbers, brackets), whole lines
//! (duplicated, dropped, swapped, spliced from another seed). Every input
//! found to panic is kept in `tests/data/fuzz/regressions/TARGET/` and
//! replayed first, every run.
//!
//! The default suite runs 10⁴ inputs (seeded, the same each run). The long
//! run: `SIGMATASK_FUZZ_INPUTS=1000000 cargo test --release --test fuzz --
//! --nocapture` (`SIGMATASK_FUZZ_SEED` picks another sequence); a panic's
//! input is written to `target/fuzz-crashes/`.

use sigmatask::cell::protocol::{self, Reply, Welcome, Wire};
use sigmatask::cell::scripted::ScriptedCell;
use sigmatask::cell::serve::{Harness, ServeOptions};
use sigmatask::cell::{CellDescription, GripOutcome, GuardedOutcome, Observation, PathOutcome};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Target {
    Task,
    Cell,
    Pairs,
    Runs,
    Server,
    Client,
    Stl,
}

const TARGETS: [Target; 7] = [
    Target::Task,
    Target::Cell,
    Target::Pairs,
    Target::Runs,
    Target::Server,
    Target::Client,
    Target::Stl,
];

impl Target {
    fn name(self) -> &'static str {
        match self {
            Target::Task => "task",
            Target::Cell => "cell",
            Target::Pairs => "pairs",
            Target::Runs => "runs",
            Target::Server => "server",
            Target::Client => "client",
            Target::Stl => "stl",
        }
    }

    /// Folders (relative to the crate) and the extensions of their seeds.
    fn seeds(self) -> &'static [(&'static str, &'static str)] {
        match self {
            Target::Task => &[
                ("tasks", "task"),
                ("tests/data/check/ok", "task"),
                ("tests/data/check/err", "task"),
                ("tests/data/exec", "task"),
                ("tests/data/fuzz/corpus/task", "task"),
            ],
            Target::Cell => &[("tasks/cells", "toml"), ("tests/data/exec/cells", "toml")],
            Target::Pairs => &[("tests/data/fuzz/corpus/pairs", "json")],
            Target::Runs => &[("tests/data/fuzz/corpus/runs", "jsonl")],
            Target::Server | Target::Client => &[("tests/data/fuzz/corpus/protocol", "ndjson")],
            Target::Stl => &[("tests/data/fuzz/corpus/stl", "stl")],
        }
    }

    fn dictionary(self) -> &'static [&'static str] {
        match self {
            Target::Task => &[
                "task",
                "part",
                "box",
                "mesh(\"tasks/parts/hex_bore.stl\", unit=mm)",
                "mesh(\"tasks/parts/bracket.stl\", unit=mm)",
                "mesh(\"/dev/zero\", unit=mm)",
                "unit=",
                "fixed",
                "pin",
                "hole",
                "at",
                "radius=",
                "length=",
                "depth=",
                "locate",
                "via",
                "camera",
                "samples=",
                "grasp",
                "planar",
                "particles=",
                "force=",
                "sigma-width=",
                "touch",
                "localize",
                "touches=",
                "insert",
                "pins=2",
                "onto",
                "spiral=elliptical",
                "spiral=circular",
                "rotate-bound=2σ",
                "pitch=",
                "release",
                "calibrate",
                "pairs=",
                "expect",
                "after",
                "shrink(x)",
                "sigma(rz)",
                ">=",
                "<=",
                "<",
                "succeeds",
                "in 99% of runs",
                "%",
                "mm",
                "m",
                "deg",
                "N",
                "µm",
                "0",
                "-0",
                "1e308",
                "-1e308",
                "1e-320",
                "NaN",
                "inf",
                "99999999999999999999",
                "(",
                ")",
                "{",
                "}",
                ",",
                "=",
                ":",
                "#",
                "\n",
                "\t",
                "\"",
                "cell \"cells/x.toml\"",
                "σ",
                "é",
                "obj1",
                "obj2",
                "obj1.p1",
                "obj2.h1",
                "label:",
            ],
            Target::Cell => &[
                "name",
                "kind",
                "\"sim\"",
                "\"scripted\"",
                "\"remote\"",
                "\"hardware\"",
                "[robot]",
                "[gripper]",
                "[[camera]]",
                "[limits]",
                "[probe]",
                "[sim]",
                "[[placement]]",
                "max_opening_m",
                "= 0.0",
                "= -1.0",
                "= 1e308",
                "= nan",
                "= inf",
                "= \"x\"",
                "= [1, 2]",
                "= [0.0, 0.0, 0.0, 0.0]",
                "quat_wxyz",
                "xyz_m",
                "cov_rot_rad2",
                "{",
                "}",
                "[",
                "]",
                "=",
                "\n",
                "#",
                "substeps = 0",
                "address = \"h:1\"",
            ],
            Target::Stl => &[
                "solid s\n",
                "endsolid s\n",
                "facet normal 0 0 1\n",
                "outer loop\n",
                "vertex 0 0 0\n",
                "vertex ",
                "endloop\n",
                "endfacet\n",
                "1e308",
                "-0",
                "NaN",
                "inf",
                "1e-320",
            ],
            Target::Pairs | Target::Runs | Target::Server | Target::Client => &[
                "{",
                "}",
                "[",
                "]",
                ":",
                ",",
                "\"",
                "null",
                "true",
                "false",
                "0",
                "-0",
                "1e308",
                "-1e308",
                "1e-320",
                "18446744073709551616",
                "-1",
                "0.5",
                "\"id\":",
                "\"op\":",
                "\"args\":",
                "\"kind\":",
                "\"header\":",
                "\"ok\":",
                "\"error\":",
                "\"xyz_m\":",
                "\"quat_wxyz\":",
                "[0,0,0,0]",
                "[1e308,1e308,1e308]",
                "\"any\"",
                "\"of\":[",
                "\"timeout\"",
                "\"count\":",
                "\"data\":\"=\"",
                "\"matrix_row_major\":",
                "\"stations\":",
                "\"seed\":",
                "\"variant\":",
                "\\u0000",
                "\n",
            ],
        }
    }
}

/// A small deterministic generator (xorshift64*).
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

fn seeds(target: Target) -> Vec<String> {
    let mut out = Vec::new();
    for (folder, ext) in target.seeds() {
        let Ok(entries) = std::fs::read_dir(root().join(folder)) else {
            continue;
        };
        let mut paths: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
        paths.sort();
        for path in paths {
            if path.extension().is_some_and(|e| e == *ext)
                && let Ok(text) = std::fs::read_to_string(&path)
            {
                match target {
                    // One line per input for the protocol.
                    Target::Server | Target::Client => out.extend(text.lines().map(str::to_string)),
                    _ => out.push(text),
                }
            }
        }
    }
    assert!(!out.is_empty(), "no seeds for {}", target.name());
    out
}

/// One mutation of `input`, with material from `others` and the dictionary.
fn mutate(noise: &mut Noise, input: &str, others: &[String], dictionary: &[&str]) -> String {
    let mut text = input.to_string();
    for _ in 0..=noise.below(4) {
        match noise.below(7) {
            // A byte changed, inserted or dropped.
            0 | 1 => {
                let mut bytes = text.into_bytes();
                if !bytes.is_empty() {
                    let at = noise.below(bytes.len());
                    match noise.below(3) {
                        0 => bytes[at] = noise.next() as u8,
                        1 => bytes.insert(at, noise.next() as u8),
                        _ => {
                            bytes.remove(at);
                        }
                    }
                }
                text = String::from_utf8_lossy(&bytes).into_owned();
            }
            // A dictionary token in place of, or beside, a token.
            2 | 3 => {
                let token = dictionary[noise.below(dictionary.len())];
                let cuts: Vec<usize> = text
                    .char_indices()
                    .filter(|(_, c)| c.is_whitespace() || "(){}[],=:\"".contains(*c))
                    .map(|(i, _)| i)
                    .collect();
                let at = if cuts.is_empty() {
                    0
                } else {
                    cuts[noise.below(cuts.len())]
                };
                let end = text[at..]
                    .char_indices()
                    .skip(1)
                    .find(|(_, c)| c.is_whitespace() || "(){}[],=:\"".contains(*c))
                    .map_or(text.len(), |(i, _)| at + i);
                if noise.below(2) == 0 {
                    text.replace_range(at..end, token);
                } else {
                    text.insert_str(at, token);
                }
            }
            // Numbers made extreme.
            4 => {
                let digits: Vec<usize> = text
                    .char_indices()
                    .filter(|(_, c)| c.is_ascii_digit())
                    .map(|(i, _)| i)
                    .collect();
                if !digits.is_empty() {
                    let at = digits[noise.below(digits.len())];
                    let extreme =
                        ["9e307", "0", "-7", "1e-310", "4294967296", "0.000"][noise.below(6)];
                    text.replace_range(at..at + 1, extreme);
                }
            }
            // Whole lines duplicated, dropped, swapped or spliced in.
            _ => {
                let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
                if lines.is_empty() {
                    lines.push(String::new());
                }
                let at = noise.below(lines.len());
                match noise.below(4) {
                    0 => {
                        let line = lines[at].clone();
                        for _ in 0..=noise.below(3) {
                            lines.insert(at, line.clone());
                        }
                    }
                    1 => {
                        lines.remove(at);
                    }
                    2 => {
                        let other = noise.below(lines.len());
                        lines.swap(at, other);
                    }
                    _ => {
                        let donor = &others[noise.below(others.len())];
                        let donor_lines: Vec<&str> = donor.lines().collect();
                        if !donor_lines.is_empty() {
                            let line = donor_lines[noise.below(donor_lines.len())].to_string();
                            lines.insert(at, line);
                        }
                    }
                }
                text = lines.join("\n");
                if input.ends_with('\n') {
                    text.push('\n');
                }
            }
        }
    }
    let mut cut = text.len().min(64 * 1024);
    while !text.is_char_boundary(cut) {
        cut -= 1;
    }
    text.truncate(cut);
    text
}

/// Runs one input through its target.
fn exercise(target: Target, input: &str, harness: &mut Harness) {
    match target {
        Target::Task => {
            let compiled = sigmatask::compile(input, None);
            let _ = compiled.preflight();
            let _ = sigmatask::diagnostic::render(
                &compiled.diagnostics,
                "fuzz.task",
                input,
                sigmatask::diagnostic::Style::Plain,
                100,
            );
        }
        Target::Cell => {
            let _ = CellDescription::from_toml(input, "fuzz.toml");
        }
        Target::Stl => {
            use sigmatask::geometry::{features, mesh::Mesh, stl};
            if let Ok(facets) = stl::parse(input.as_bytes())
                && let Ok(mesh) = Mesh::from_facets(&facets, 1e-3)
            {
                let (lo, hi) = mesh.bounds();
                let c = (lo + hi) / 2.0;
                let depth = (hi.z - lo.z) / 2.0;
                let bottom = nalgebra::Vector3::new(c.x, c.y, lo.z);
                let _ = features::find_hole(&mesh, &bottom, 0.002, depth);
                let top = nalgebra::Vector3::new(c.x, c.y, hi.z);
                let _ = features::find_pin_seat(&mesh, &top, 0.002);
                let _ = mesh.section_hull(c.z);
                let _ = mesh.centroid();
            }
        }
        Target::Pairs => {
            let _ = sigmatask::calibration::calibrate_text(input);
        }
        Target::Runs => {
            if let Ok(runs) = sigmatask::campaign::read_runs(input) {
                let records = sigmatask::campaign::in_order(runs.trials, &runs.header.variants);
                let summaries = sigmatask::campaign::summarize(&records);
                let _ = sigmatask::campaign::table(&summaries);
                let _ = sigmatask::campaign::faults_by_step(&records);
            }
        }
        Target::Server => {
            let _ = harness.answer(input);
            let _ = protocol::parse_request(input);
        }
        Target::Client => {
            if let Ok(reply) = serde_json::from_str::<Reply>(input)
                && let Some(ok) = reply.ok
            {
                macro_rules! decode {
                    ($wire:ty, $lib:ty) => {
                        if let Ok(on) = serde_json::from_value::<$wire>(ok.clone()) {
                            let _ = <$lib>::from_wire(&on);
                        }
                    };
                }
                decode!(protocol::WireObservation, Observation);
                decode!(protocol::WireGuardedOutcome, GuardedOutcome);
                decode!(protocol::WirePathOutcome, PathOutcome);
                decode!(protocol::WireGrip, GripOutcome);
                decode!(protocol::Pose, nalgebra::Isometry3<f64>);
                if let Ok(welcome) = serde_json::from_value::<Welcome>(ok.clone())
                    && let Ok(facts) = serde_json::to_value(&welcome.cell)
                {
                    let _ = CellDescription::from_json(facts, "fuzz facts");
                }
            }
        }
    }
}

fn harness() -> Harness {
    Harness::new(
        Box::new(ScriptedCell::new()),
        &CellDescription::builtin(),
        ServeOptions::default(),
    )
}

/// Runs `input`; on a panic, keeps it and says where.
fn run_one(target: Target, input: &str, harness: &mut Harness) -> Result<Duration, String> {
    let started = Instant::now();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        exercise(target, input, harness)
    }));
    let took = started.elapsed();
    match outcome {
        Ok(()) => Ok(took),
        Err(panic) => {
            let message = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            let dir = root().join("target/fuzz-crashes").join(target.name());
            let _ = std::fs::create_dir_all(&dir);
            let file = dir.join(format!("{:016x}", sigmatask_hash(input)));
            let _ = std::fs::write(&file, input);
            *harness = self::harness();
            Err(format!(
                "{} panicked: {message}; input kept in {} (move it to tests/data/fuzz/regressions/{}/)",
                target.name(),
                file.display(),
                target.name()
            ))
        }
    }
}

fn sigmatask_hash(input: &str) -> u64 {
    u64::from_str_radix(&sigmatask::campaign::fingerprint(&[input]), 16).unwrap_or(0)
}

#[test]
fn regressions_found_by_fuzzing_stay_fixed() {
    let mut harness = harness();
    for target in TARGETS {
        let dir = root()
            .join("tests/data/fuzz/regressions")
            .join(target.name());
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            let input = std::fs::read_to_string(entry.path()).unwrap_or_default();
            if let Err(message) = run_one(target, &input, &mut harness) {
                panic!("{}: {message}", entry.path().display());
            }
        }
    }
}

#[test]
fn fuzzed_inputs_never_panic_nor_take_a_second() {
    let inputs: usize = std::env::var("SIGMATASK_FUZZ_INPUTS")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(10_000);
    let seed: u64 = std::env::var("SIGMATASK_FUZZ_SEED")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(0x5eed);
    let mut noise = Noise(seed | 1);
    let pools: Vec<(Target, Vec<String>)> = TARGETS.iter().map(|&t| (t, seeds(t))).collect();
    let mut harness = harness();
    // A watchdog: an input that runs for 20 s is a hang; it is kept and
    // the run ends.
    let current = std::sync::Arc::new(std::sync::Mutex::new((Instant::now(), "", String::new())));
    {
        let current = current.clone();
        std::thread::spawn(move || {
            loop {
                std::thread::sleep(Duration::from_secs(1));
                let (since, target, input) = &*current.lock().unwrap_or_else(|e| e.into_inner());
                if since.elapsed() > Duration::from_secs(20) {
                    let dir = root().join("target/fuzz-crashes").join(target);
                    let _ = std::fs::create_dir_all(&dir);
                    let file = dir.join(format!("hang-{:016x}", sigmatask_hash(input)));
                    let _ = std::fs::write(&file, input);
                    eprintln!("a {target} input hangs (20 s): kept in {}", file.display());
                    std::process::exit(101);
                }
            }
        });
    }
    let mut slowest = (Duration::ZERO, Target::Task, String::new());
    let mut failures = Vec::new();
    let started = Instant::now();
    for i in 0..inputs {
        let (target, pool) = &pools[i % pools.len()];
        let base = &pool[noise.below(pool.len())];
        let input = mutate(&mut noise, base, pool, target.dictionary());
        *current.lock().unwrap_or_else(|e| e.into_inner()) =
            (Instant::now(), target.name(), input.clone());
        match run_one(*target, &input, &mut harness) {
            Ok(took) if took > slowest.0 => slowest = (took, *target, input),
            Ok(_) => {}
            Err(message) => failures.push(message),
        }
        // The server's session state is rebuilt now and then, so that a
        // prepared cell and an unprepared one are both exercised.
        if i % 997 == 0 {
            harness = self::harness();
        }
    }
    println!(
        "{inputs} inputs in {:.1} s; the slowest: {:.3} s ({}, {} bytes)",
        started.elapsed().as_secs_f64(),
        slowest.0.as_secs_f64(),
        slowest.1.name(),
        slowest.2.len()
    );
    assert!(
        failures.is_empty(),
        "{} panics:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(
        slowest.0 < Duration::from_secs(1),
        "a {} input took {:.2} s: {:?}",
        slowest.1.name(),
        slowest.0.as_secs_f64(),
        &slowest.2[..slowest.2.len().min(400)]
    );
}
