//! Benchmarks of the simulated cell (divan): a compliant spiral search in
//! contact, 5 s of cell time. Run: `cargo bench --bench sim`. The ratio of
//! simulated to wall time is 5 s divided by the reported time.

use divan::Bencher;

#[path = "../tests/common/search.rs"]
mod search;

fn main() {
    divan::main();
}

/// 5 s of spiral search pressed on the pin's top, never over the hole.
#[divan::bench(sample_count = 10)]
fn spiral_search_in_contact_5_s(bencher: Bencher) {
    bencher
        .with_inputs(|| search::pressed_on_the_pin(2.5e-3, 1))
        .bench_local_values(|(mut cell, pin)| {
            let path = search::spiral([pin[0], pin[1] + 2.5e-3], 0.5e-3, 0.8e-3);
            let repeated: Vec<_> = path.iter().cycle().take(path.len() * 50).copied().collect();
            search::search(cell.as_mut(), repeated, 5.0, 5.0)
        });
}
