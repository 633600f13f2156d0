//! Benchmarks of the checker and the renderer (divan): a file of N duplicate
//! part declarations (N − 1 diagnostics), checked and rendered, for N of
//! 5 000 and 20 000. Linear work shows as a 4× time for 4× the file; the
//! target is 20 000 diagnostics in under 2 s. Run: `cargo bench --bench check`.

fn main() {
    divan::main();
}

fn duplicates(n: usize) -> String {
    let mut source = String::from("task duplicates\n");
    for _ in 0..n {
        source.push_str("part obj1 = box(20 mm, 50 mm, 110 mm)\n");
    }
    source
}

#[divan::bench(args = [5_000, 20_000], sample_count = 5)]
fn check_and_render_duplicates(bencher: divan::Bencher, n: usize) {
    let source = duplicates(n);
    bencher.bench_local(|| {
        let compiled = sigmatask::compile(&source, None);
        assert_eq!(compiled.diagnostics.len(), n - 1);
        sigmatask::diagnostic::render(
            &compiled.diagnostics,
            "duplicates.task",
            &source,
            sigmatask::diagnostic::Style::Plain,
            100,
        )
    });
}
