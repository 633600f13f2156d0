//! Measures the capture width of the compliant search in the simulated cell:
//! straight passes at a lateral offset from the hole, pressed at 10 N and
//! followed at 2 mm/s, caught when the depth drops by 1 mm (the executor's
//! detector). One pin (obj1 with one pin, obj2 with one hole), or two 24 mm
//! apart. Passes run along x (across the pins' line) and along y (along it).
//! The set-up is the tests' pin-search scenario (`tests/common/search.rs`).
//!
//! ```sh
//! cargo run --release --example capture            # one pin and two
//! ```
//!
//! The `[search] capture_ratio` of the cell files comes from such passes.

use nalgebra::Point3;
use sigmatask::cell::{PathOutcome, StopReason};

#[path = "../tests/common/search.rs"]
#[allow(dead_code)]
mod search;

/// Whether a straight pass `offset` (m) off the holes' axes, along x or y,
/// 3 mm either side of them, drops into the holes.
fn caught(pins: usize, along_x: bool, offset: f64, seed: u64) -> bool {
    let (start, end) = if along_x {
        ([-0.003, offset], [0.003, offset])
    } else {
        ([offset, -0.003], [offset, 0.003])
    };
    let (mut cell, pin) = search::pressed_on(&search::parts_with(pins), start, seed);
    let path = (0..=60)
        .map(|i| {
            let f = i as f64 / 60.0;
            Point3::new(
                pin[0] + start[0] + (end[0] - start[0]) * f,
                pin[1] + start[1] + (end[1] - start[1]) * f,
                0.0,
            )
        })
        .collect();
    matches!(
        search::search_until(cell.as_mut(), path, 10.0, 10.0, 1e-3),
        PathOutcome::Stopped {
            reason: StopReason::DepthDrop { .. },
            ..
        }
    )
}

fn main() {
    let offsets = [0.0, 0.2, 0.3, 0.4, 0.5, 0.6];
    println!(
        "pins  pass     offset mm: {}",
        offsets.map(|o| format!("{o:>5.1}")).join("")
    );
    for pins in [1, 2] {
        for along_x in [true, false] {
            let row: Vec<String> = offsets
                .iter()
                .map(|&o| {
                    let hits = (0..3)
                        .filter(|&seed| caught(pins, along_x, o * 1e-3, seed))
                        .count();
                    format!("{:>5}", format!("{hits}/3"))
                })
                .collect();
            let pass = if along_x { "along x" } else { "along y" };
            println!("{pins:>4}  {pass}  caught:    {}", row.join(""));
        }
    }
}
