//! The command line, run as a user runs it: `check`, `run`, `test`.

use std::process::Command;

fn sigmatask(args: &[&str]) -> (i32, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_sigmatask"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the binary runs");
    (
        output.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

#[test]
fn check_accepts_the_shipped_tasks() {
    let (code, stdout, _) = sigmatask(&["check", "tasks/single_pin.task", "tasks/double_pin.task"]);
    assert_eq!(code, 0, "{stdout}");
    assert!(
        stdout.contains("checked 2 files: 0 errors, 0 warnings"),
        "{stdout}"
    );
}

#[test]
fn check_reports_errors_with_exit_status_1() {
    let (code, stdout, _) = sigmatask(&["check", "tests/data/check/err/0039_five_mistakes.task"]);
    assert_eq!(code, 1);
    assert!(
        stdout.contains("sigmatask::check::unknown_camera"),
        "{stdout}"
    );
    assert!(
        stdout.contains("checked 1 file: 5 errors, 0 warnings"),
        "{stdout}"
    );
}

#[test]
fn a_missing_file_is_exit_status_2_with_a_message() {
    let (code, stdout, stderr) =
        sigmatask(&["check", "no/such/file.task", "tasks/single_pin.task"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("cannot read no/such/file.task"), "{stderr}");
    assert!(stdout.contains("1 file unreadable"), "{stdout}");
    assert!(!stderr.contains("panicked"));
}

#[test]
fn cli_run_prints_the_table_and_writes_the_json() {
    let json = std::env::temp_dir().join(format!("sigmatask-trace-{}.json", std::process::id()));
    let json_arg = json.display().to_string();
    let (code, stdout, stderr) = sigmatask(&[
        "run",
        "tests/data/exec/locate.task",
        "--seed",
        "3",
        "--json",
        &json_arg,
    ]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(stdout.contains("first: locate obj1 via camera"), "{stdout}");
    assert!(stdout.contains("PASS  line  13"), "{stdout}");
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("written")).expect("JSON");
    assert_eq!(written["seed"], 3);
    let _ = std::fs::remove_file(json);
}

#[test]
fn cli_run_refuses_what_it_cannot_run_with_exit_status_2() {
    let (code, stdout, _) = sigmatask(&["run", "tasks/double_pin.task"]);
    assert_eq!(code, 2);
    assert!(
        stdout.contains("sigmatask::exec::not_available"),
        "{stdout}"
    );
}

#[test]
fn cli_test_counts_expectations_and_ends_with_the_plain_line() {
    let (code, stdout, stderr) = sigmatask(&["test", "tests/data/exec", "--runs", "4"]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(
        stdout.lines().any(|l| l == "12 passed, 0 failed"),
        "{stdout}"
    );
    assert!(stdout.contains("4/4 runs"));
}

#[test]
fn campaign_runs_every_variant_on_the_same_seeds_and_writes_json_lines() {
    let json =
        std::env::temp_dir().join(format!("sigmatask-campaign-{}.jsonl", std::process::id()));
    let json_arg = json.display().to_string();
    let (code, stdout, stderr) = sigmatask(&[
        "campaign",
        "tests/data/exec/grasp.task",
        "--trials",
        "2",
        "--vary",
        "particles=500,1000",
        "--jobs",
        "2",
        "--json",
        &json_arg,
    ]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(
        stdout.contains("particles=500") && stdout.contains("particles=1000"),
        "{stdout}"
    );
    assert_eq!(stdout.matches("2/2").count(), 2, "{stdout}");
    let lines = std::fs::read_to_string(&json).expect("written");
    let records: Vec<serde_json::Value> = lines
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(records.len(), 4);
    let seeds = |variant: &str| -> Vec<u64> {
        records
            .iter()
            .filter(|r| r["variant"] == variant)
            .filter_map(|r| r["seed"].as_u64())
            .collect()
    };
    assert_eq!(seeds("particles=500"), seeds("particles=1000"));
    let _ = std::fs::remove_file(json);
    // An option no step takes is bad input.
    let (code, _, stderr) = sigmatask(&[
        "campaign",
        "tests/data/exec/grasp.task",
        "--vary",
        "spiral=circular",
    ]);
    assert_eq!(code, 2, "{stderr}");
}
