//! Seeded runs of a task in its simulated cell, in parallel: the traces of
//! seeds `0..n`, in seed order (each run its own world and seed, so the
//! result does not depend on the thread count).

use rayon::prelude::*;
use sigmatask::exec::{ExecConfig, Trace};
use std::path::Path;

/// The traces of `task` (relative to the crate) over seeds `0..n`, in the
/// task's own cell or in `cell` (relative to the crate).
pub fn traces(task: &str, cell: Option<&str>, n: u64) -> Vec<Trace> {
    traces_configured(task, cell, n, |_| {})
}

/// [`traces`], each run's configuration changed by `configure`.
pub fn traces_configured(
    task: &str,
    cell: Option<&str>,
    n: u64,
    configure: impl Fn(&mut ExecConfig) + Sync,
) -> Vec<Trace> {
    traces_over(task, cell, 0..n, configure)
}

/// [`traces_configured`] over the given seeds.
pub fn traces_over(
    task: &str,
    cell: Option<&str>,
    seeds: std::ops::Range<u64>,
    configure: impl Fn(&mut ExecConfig) + Sync,
) -> Vec<Trace> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join(task);
    let source = std::fs::read_to_string(&path).expect("task");
    let cell_path = cell.map(|c| root.join(c));
    let compiled = sigmatask::compile_in(&source, Some(&path), cell_path.as_deref());
    let task = compiled.task.expect("checks");
    seeds
        .into_par_iter()
        .map(|seed| {
            let mut cell = sigmatask::cell::open(&compiled.cell, seed).expect("opens");
            let mut config = ExecConfig {
                seed,
                ..Default::default()
            };
            configure(&mut config);
            sigmatask::exec::run(&task, &compiled.cell, &mut cell, &config).expect("runs")
        })
        .collect()
}
