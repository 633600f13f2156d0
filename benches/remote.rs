//! Benchmarks of the remote cell (divan): one request's round trip on
//! loopback, and `tasks/single_pin.task` (seed 5) through a served
//! simulated cell against the same run in-process. Run: `cargo bench
//! --bench remote`; the targets are a median round trip of at most
//! 200 µs and a served run of at most 1.2× the in-process wall time.

use divan::Bencher;
use sigmatask::cell::remote::RemoteCell;
use sigmatask::cell::serve::{Opener, Running, ServeOptions, Server, SessionStart};
use sigmatask::cell::{self, Cell, CellDescription, CellError, Observation, PartGeometry};
use sigmatask::exec::ExecConfig;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

fn main() {
    divan::main();
}

/// A cell that answers at once: what is measured is the protocol.
struct Instant;

impl Cell for Instant {
    fn name(&self) -> &str {
        "instant"
    }

    fn now(&self) -> f64 {
        0.0
    }

    fn observe(
        &mut self,
        _: &str,
        _: &PartGeometry,
        _: Option<&nalgebra::Isometry3<f64>>,
    ) -> Result<Observation, CellError> {
        Err(CellError::NotSupported {
            capability: "a camera".to_string(),
        })
    }

    fn tool_pose(&mut self) -> Result<nalgebra::Isometry3<f64>, CellError> {
        Ok(nalgebra::Isometry3::translation(0.5, 0.0, 0.3))
    }
}

fn serve(open: Arc<Opener>) -> Running {
    let options = ServeOptions {
        truth: true,
        ..ServeOptions::default()
    };
    Server::bind("127.0.0.1:0", options, open, Arc::new(|_: &str| {}))
        .expect("binds")
        .spawn()
        .expect("serves")
}

/// `tool_pose` through `RemoteCell` and `sigmatask::cell::serve`.
#[divan::bench(sample_count = 2000)]
fn round_trip_tool_pose(bencher: Bencher) {
    let server = serve(Arc::new(|_: &SessionStart| {
        Ok((
            Box::new(Instant) as Box<dyn Cell>,
            CellDescription::builtin(),
        ))
    }));
    let mut cell = RemoteCell::connect_to(
        &server.address().to_string(),
        "",
        None,
        Duration::from_secs(5),
    )
    .expect("a session");
    cell.prepare(&[]).expect("prepared");
    bencher.bench_local(|| cell.tool_pose().expect("a pose"));
}

fn single_pin() -> (sigmatask::Compiled, CellDescription) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let task = root.join("tasks/single_pin.task");
    let cell = root.join("tasks/cells/vs060.toml");
    let source = std::fs::read_to_string(&task).expect("task");
    let compiled = sigmatask::compile_in(&source, Some(&task), Some(&cell));
    let description = compiled.cell.clone();
    (compiled, description)
}

fn config() -> ExecConfig {
    ExecConfig {
        seed: 5,
        ..ExecConfig::default()
    }
}

/// `single_pin` seed 5 in-process.
#[divan::bench(sample_count = 10)]
fn single_pin_in_process(bencher: Bencher) {
    let (compiled, description) = single_pin();
    bencher.bench_local(|| {
        let mut sim = cell::open(&description, 5).expect("opens");
        compiled.run(&mut sim, &config()).expect("runs")
    });
}

/// `single_pin` seed 5 through a served simulated cell (a session per run,
/// ground truth served for the trace's NEES, as in-process).
#[divan::bench(sample_count = 10)]
fn single_pin_served(bencher: Bencher) {
    let (compiled, description) = single_pin();
    let served = description.clone();
    let server = serve(Arc::new(move |start: &SessionStart| {
        let sim = cell::open(&served, start.seed.unwrap_or(0)).map_err(|e| e.to_string())?;
        Ok((sim, served.clone()))
    }));
    let address = server.address().to_string();
    bencher.bench_local(|| {
        let mut remote = RemoteCell::connect_to(&address, "", Some(5), Duration::from_secs(5))
            .expect("a session");
        compiled.run(&mut remote, &config()).expect("runs")
    });
}
