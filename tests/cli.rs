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
    let (code, stdout, _) = sigmatask(&["run", "tests/data/refused/three_pins.task"]);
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
        stdout.lines().any(|l| l == "27 passed, 0 failed"),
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
    assert_eq!(records.len(), 5, "a header and four trials");
    assert_eq!(records[0]["header"]["variants"][1], "particles=1000");
    let mut seeds_in_file: Vec<(String, u64)> = records[1..]
        .iter()
        .map(|r| {
            (
                r["variant"].as_str().unwrap_or("").to_string(),
                r["seed"].as_u64().unwrap_or(99),
            )
        })
        .collect();
    seeds_in_file.sort();
    assert_eq!(seeds_in_file.len(), 4);
    let seeds = |variant: &str| -> Vec<u64> {
        records
            .iter()
            .filter(|r| r["variant"] == variant)
            .filter_map(|r| r["seed"].as_u64())
            .collect()
    };
    let (mut a, mut b) = (seeds("particles=500"), seeds("particles=1000"));
    a.sort();
    b.sort();
    assert_eq!(
        a, b,
        "the lines come as trials finish; the seeds are the same"
    );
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

#[test]
fn calibrate_reads_pairs_and_prints_lines_for_a_cell_file() {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    // A camera 1 m off the workspace; 30 pairs, the pattern poses exact
    // except for a known 0.2 mm wobble, half as quaternions, half as
    // matrices.
    let x = Isometry3::from_parts(
        Translation3::new(0.7, 0.0, 0.7),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -2.356),
    );
    let y = Isometry3::translation(0.0, 0.0, 0.1);
    let pose_json = |p: &Isometry3<f64>, matrix: bool| {
        if matrix {
            let m = p.to_homogeneous();
            let entries: Vec<f64> = (0..4)
                .flat_map(|i| (0..4).map(move |j| m[(i, j)]))
                .collect();
            serde_json::json!({ "matrix_row_major": entries })
        } else {
            let q = p.rotation.quaternion();
            serde_json::json!({ "xyz_m": [p.translation.x, p.translation.y, p.translation.z], "quat_wxyz": [q.w, q.i, q.j, q.k] })
        }
    };
    let stations: Vec<serde_json::Value> = (0..60)
        .map(|i| {
            let f = i as f64;
            let g = Isometry3::new(
                Vector3::new(0.4 + 0.1 * (f * 0.37).sin(), 0.15 * (f * 0.61).cos(), 0.3),
                Vector3::new(0.4 * (f * 1.3).sin(), 0.4 * (f * 0.7).cos(), 1.2 * (f * 0.5).sin()),
            );
            let seen = x.inverse() * g * y * Isometry3::translation(2e-4 * (f * 2.1).sin(), 0.0, 0.0);
            serde_json::json!({ "base_from_gripper": pose_json(&g, i % 2 == 0), "camera_from_pattern": pose_json(&seen, i % 2 == 1) })
        })
        .collect();
    let file = serde_json::json!({
        "stations": stations,
        "noise": { "robot_position_sigma_m": 0.0003, "robot_orientation_sigma_rad": 0.0005,
                   "camera_lateral_sigma_m": 0.0004, "camera_depth_sigma_m": 0.0016,
                   "camera_rotation_sigma_rad": [0.005, 0.005, 0.003] }
    });
    let dir = std::env::temp_dir();
    let pairs = dir.join(format!("sigmatask-pairs-{}.json", std::process::id()));
    let out = dir.join(format!("sigmatask-camera-{}.json", std::process::id()));
    std::fs::write(&pairs, file.to_string()).expect("written");
    let (code, stdout, stderr) = sigmatask(&[
        "calibrate",
        &pairs.display().to_string(),
        "--out",
        &out.display().to_string(),
    ]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(stdout.contains("from 30 pairs"), "{stdout}");
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("out")).expect("JSON");
    let xyz = &result["base_from_camera"]["xyz_m"];
    let error = ((xyz[0].as_f64().unwrap() - 0.7).powi(2)
        + xyz[1].as_f64().unwrap().powi(2)
        + (xyz[2].as_f64().unwrap() - 0.7).powi(2))
    .sqrt();
    assert!(error < 3e-3, "{error}");
    // The printed lines are a valid [[camera]] table.
    let lines: String = stdout
        .lines()
        .filter(|l| !l.starts_with('#'))
        .collect::<Vec<_>>()
        .join("\n");
    let cell = format!(
        "name = \"c\"\n[gripper]\nmax_opening_m = 0.085\n[[camera]]\nname = \"camera\"\n{lines}\n"
    );
    let description = sigmatask::cell::CellDescription::from_toml(&cell, "c.toml").expect("loads");
    assert!(description.cameras[0].cross_covariance().norm() > 0.0);
    let _ = (std::fs::remove_file(pairs), std::fs::remove_file(out));
    // Bad input: exit status 2 with the reason.
    let (code, _, stderr) = sigmatask(&["calibrate", "Cargo.toml"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("pairs file"), "{stderr}");
}

#[test]
fn a_closed_pipe_ends_the_output_without_a_panic() {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_sigmatask"))
        .args(["check", "tests/data/check/err/0039_five_mistakes.task"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts");
    drop(child.stdout.take());
    let output = child.wait_with_output().expect("ends");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// One Ctrl-C during a run: the seconds from the signal to the run's end,
/// after checking its exit status and its partial trace.
fn cancelled_run(attempt: usize) -> f64 {
    let dir =
        std::env::temp_dir().join(format!("sigmatask-cancel-{}-{attempt}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a folder");
    let json = dir.join("trace.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_sigmatask"))
        .args(["run", "tasks/single_pin.task", "--seed", "3", "--json"])
        .arg(&json)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("starts");
    std::thread::sleep(std::time::Duration::from_millis(700));
    let signalled = std::time::Instant::now();
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(kill.success());
    let status = child.wait().expect("ends");
    let after = signalled.elapsed().as_secs_f64();
    assert_eq!(status.code(), Some(130), "{status:?}");
    let trace: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("the partial trace"))
            .expect("JSON");
    assert_eq!(trace["outcome"], "cancelled");
    let steps = trace["steps"].as_array().expect("steps");
    assert_eq!(
        steps.last().expect("a step")["outcome"]["kind"],
        "cancelled"
    );
    let _ = std::fs::remove_dir_all(&dir);
    after
}

/// The run ends within a second of the signal. The other tests of this
/// file run their own processes beside it, on as few as two cores, and
/// once starved it of the CPU for 1.8 s: a slow end counts only if it
/// happens three times running.
#[test]
fn ctrl_c_cancels_a_run_exits_130_and_writes_the_partial_trace() {
    let mut latencies = Vec::new();
    for attempt in 0..3 {
        let after = cancelled_run(attempt);
        latencies.push(after);
        if after < 1.0 {
            return;
        }
    }
    panic!("ended {latencies:.2?} s after SIGINT");
}

#[test]
fn a_rate_passes_only_when_the_runs_show_it() {
    let (code, out, _) = sigmatask(&["test", "tests/data/rates/locate_99.task", "--runs", "10"]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("OPEN"), "{out}");
    assert!(out.contains("10/10 runs, rate 69.2–100.0%"), "{out}");
    assert!(
        out.contains("368 runs, all passing, would show it"),
        "{out}"
    );
    assert!(!out.contains("PASS"), "{out}");
    let (code, out, _) = sigmatask(&["test", "tests/data/rates/locate_99.task", "--runs", "368"]);
    assert_eq!(code, 0, "{out}");
    assert!(
        out.contains("PASS") && out.contains("368/368 runs"),
        "{out}"
    );
}

#[test]
fn an_output_path_that_cannot_be_written_is_refused_before_anything_runs() {
    let started = std::time::Instant::now();
    let (code, out, err) = sigmatask(&[
        "run",
        "tasks/single_pin.task",
        "--json",
        "/no/such/dir/x.json",
    ]);
    assert_eq!(code, 2, "{out}{err}");
    assert!(err.contains("there is no folder /no/such/dir"), "{err}");
    assert!(err.contains("checked before anything ran"), "{err}");
    assert!(out.is_empty(), "no step ran: {out}");
    assert!(started.elapsed().as_secs_f64() < 5.0);
    let (code, _, err) = sigmatask(&[
        "campaign",
        "tasks/single_pin.task",
        "--plot",
        "/no/such/dir/p.svg",
    ]);
    assert_eq!(code, 2, "{err}");
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("sigmatask-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a folder");
    dir
}

#[test]
fn an_interrupted_campaign_keeps_every_finished_trial_and_resume_completes_it() {
    let dir = scratch("resume");
    let (partial, full) = (dir.join("partial.jsonl"), dir.join("full.jsonl"));
    let args = [
        "campaign",
        "tests/data/exec/locate.task",
        "--trials",
        "1500",
        "--jobs",
        "1",
    ];
    let child = Command::new(env!("CARGO_BIN_EXE_sigmatask"))
        .args(args)
        .arg("--json")
        .arg(&partial)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("starts");
    // Interrupt once some trials are in the file.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while std::fs::read_to_string(&partial).map_or(0, |t| t.lines().count()) < 20 {
        assert!(std::time::Instant::now() < deadline, "no trials written");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(kill.success());
    let output = child.wait_with_output().expect("ends");
    assert_eq!(output.status.code(), Some(130));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("`--resume` runs the rest"), "{stderr}");
    let text = std::fs::read_to_string(&partial).expect("the partial file");
    assert!(text.ends_with('\n'));
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines.len() > 20 && lines.len() < 1501,
        "{} lines",
        lines.len()
    );
    for line in &lines {
        serde_json::from_str::<serde_json::Value>(line).expect("every line is complete JSON");
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains(&format!("{}/{}", lines.len() - 1, lines.len() - 1)),
        "{stdout}"
    );

    let resumed = Command::new(env!("CARGO_BIN_EXE_sigmatask"))
        .args(args)
        .arg("--json")
        .arg(&partial)
        .arg("--resume")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("resumes");
    let whole = Command::new(env!("CARGO_BIN_EXE_sigmatask"))
        .args(args)
        .arg("--json")
        .arg(&full)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs");
    assert!(resumed.status.success() && whole.status.success());
    assert_eq!(
        String::from_utf8_lossy(&resumed.stdout),
        String::from_utf8_lossy(&whole.stdout)
    );
    assert_eq!(
        std::fs::read_to_string(&partial)
            .expect("file")
            .lines()
            .count(),
        1501
    );
    // Another campaign's file is not resumed.
    let (code, _, err) = sigmatask(&[
        "campaign",
        "tests/data/exec/locate.task",
        "--trials",
        "1500",
        "--seed",
        "7",
        "--resume",
        "--json",
        partial.to_str().expect("utf-8"),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("written for another campaign"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn two_shards_summarized_print_the_single_run_table() {
    let dir = scratch("shards");
    let path = |name: &str| dir.join(name).to_str().expect("utf-8").to_string();
    let base = [
        "campaign",
        "tests/data/exec/grasp.task",
        "--trials",
        "6",
        "--vary",
        "particles=200,400",
    ];
    let mut single: Vec<&str> = base.to_vec();
    let whole = path("whole.jsonl");
    single.extend(["--json", &whole]);
    let (code, table, err) = sigmatask(&single);
    assert_eq!(code, 0, "{err}");
    for (i, name) in ["s0.jsonl", "s1.jsonl"].iter().enumerate() {
        let shard = format!("{i}/2");
        let file = path(name);
        let mut args: Vec<&str> = base.to_vec();
        args.extend(["--shard", &shard, "--json", &file]);
        let (code, out, err) = sigmatask(&args);
        assert_eq!(code, 0, "{err}");
        assert!(out.contains(&format!("(shard {i}/2)")), "{out}");
    }
    let (code, merged, err) = sigmatask(&["summarize", &path("s1.jsonl"), &path("s0.jsonl")]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(merged, table);
    let (code, _, err) = sigmatask(&["summarize", &path("s0.jsonl"), "tests/data/exec/grasp.task"]);
    assert_eq!(code, 2, "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_fault_campaign_accounts_for_every_trial_and_counts_faults_per_step() {
    let (code, out, err) = sigmatask(&[
        "campaign",
        "tests/data/exec/grasp.task",
        "--trials",
        "40",
        "--faults",
        "0.1",
    ]);
    assert_eq!(code, 1, "some trials fault: {out}{err}");
    assert!(!err.contains("panicked"), "{err}");
    let faults = out
        .lines()
        .find(|l| l.starts_with("faults (p = 0.1 per cell call):"))
        .unwrap_or_else(|| panic!("{out}"));
    let failed = out.lines().filter(|l| l.starts_with("failed:")).count();
    let faulted: usize = faults
        .split(": ")
        .nth(2)
        .map(|list| {
            list.split(", ")
                .filter_map(|s| s.rsplit(' ').next()?.parse::<usize>().ok())
                .sum()
        })
        .unwrap_or(0);
    assert!(faulted > 0 && faulted <= failed, "{out}");
    assert!(out.contains("/40 "), "every trial is counted: {out}");
    let (code, _, err) = sigmatask(&["run", "tasks/single_pin.task", "--faults", "1.5"]);
    assert_eq!(code, 2, "{err}");
}
