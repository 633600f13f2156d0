//! The remote cell end to end: `sigmatask serve` and `RemoteCell`, the
//! Python mock, the lease, refusals, and random messages.

use sigmatask::cell::intercept::{Intercept, Intercepted, Reply};
use sigmatask::cell::protocol::{self, Op};
use sigmatask::cell::remote::RemoteCell;
use sigmatask::cell::scripted::ScriptedCell;
use sigmatask::cell::serve::{Harness, Opener, Running, ServeOptions, Server, SessionStart};
use sigmatask::cell::{
    self, CancelToken, Cell, CellDescription, CellError, CompliantPath, GuardedMove,
    GuardedOutcome, PathOutcome, StopCondition,
};
use sigmatask::cell::{Call, PartGeometry};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sigmatask-remote-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a folder");
    dir
}

/// A child whose first stdout line is `listening on HOST:PORT`: the child
/// and the address. The child is killed when the guard drops.
struct Served {
    child: Child,
    address: String,
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn listening(mut command: Command) -> Served {
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("the server starts");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("a first line");
    let address = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("the first line is `listening on HOST:PORT`, not {line:?}"))
        .to_string();
    Served { child, address }
}

fn remote_file(dir: &Path, address: &str, token: Option<&str>) -> PathBuf {
    let mut text = format!("kind = \"remote\"\naddress = \"{address}\"\n");
    if let Some(token) = token {
        std::fs::write(dir.join("token"), token).expect("token");
        text.push_str("token_file = \"token\"\n");
    }
    let path = dir.join("remote.toml");
    std::fs::write(&path, text).expect("remote.toml");
    path
}

fn sigmatask(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sigmatask"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("runs")
}

/// A trace without what a process boundary changes: wall times and the
/// cell's name.
fn comparable(trace: &str) -> serde_json::Value {
    fn strip(value: &mut serde_json::Value) {
        match value {
            serde_json::Value::Object(map) => {
                for key in ["compute_time_s", "cell_wall_time_s", "compute_s", "cell"] {
                    map.remove(key);
                }
                map.values_mut().for_each(strip);
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut value = serde_json::from_str(trace).expect("a trace");
    strip(&mut value);
    value
}

#[test]
fn a_task_through_sigmatask_serve_gives_the_in_process_trace() {
    let dir = scratch("same");
    std::fs::write(dir.join("T"), "0123456789abcdef0123456789abcdef\n").expect("token");
    let mut serve = Command::new(env!("CARGO_BIN_EXE_sigmatask"));
    serve
        .args(["serve", "tasks/cells/vs060.toml", "--listen", "127.0.0.1:0"])
        .arg("--token-file")
        .arg(dir.join("T"))
        .args(["--seed", "5", "--truth"])
        .current_dir(root());
    let served = listening(serve);
    let remote = remote_file(
        &dir,
        &served.address,
        Some("0123456789abcdef0123456789abcdef"),
    );
    let (r, l) = (dir.join("r.json"), dir.join("l.json"));
    let through = sigmatask(&[
        "run",
        "tasks/single_pin.task",
        "--cell",
        remote.to_str().expect("utf-8"),
        "--seed",
        "5",
        "--json",
        r.to_str().expect("utf-8"),
    ]);
    assert!(
        through.status.success(),
        "{}{}",
        String::from_utf8_lossy(&through.stdout),
        String::from_utf8_lossy(&through.stderr)
    );
    let local = sigmatask(&[
        "run",
        "tasks/single_pin.task",
        "--cell",
        "tasks/cells/vs060.toml",
        "--seed",
        "5",
        "--json",
        l.to_str().expect("utf-8"),
    ]);
    assert!(local.status.success());
    let (r, l) = (
        std::fs::read_to_string(&r).expect("the served trace"),
        std::fs::read_to_string(&l).expect("the local trace"),
    );
    assert!(r.contains("\"nees\""), "truth is served with --truth");
    assert_eq!(comparable(&r), comparable(&l));
    let _ = std::fs::remove_dir_all(&dir);
}

fn python_mock(dir: &Path, token: &str) -> Served {
    std::fs::write(dir.join("mock.token"), token).expect("token");
    let mut command = Command::new("python3");
    command
        .args([
            "-m",
            "sigmatask_cell.mock",
            "--listen",
            "127.0.0.1:0",
            "--truth",
        ])
        .arg("--token-file")
        .arg(dir.join("mock.token"))
        .current_dir(root().join("python"));
    listening(command)
}

#[test]
fn the_rust_client_locates_and_touches_against_the_python_mock() {
    let dir = scratch("python");
    let mock = python_mock(&dir, "py-token-0123456789");
    let remote = remote_file(&dir, &mock.address, Some("py-token-0123456789"));
    let task = dir.join("locate.task");
    std::fs::write(
        &task,
        "task locate_mock\npart obj1 = box(20 mm, 50 mm, 110 mm)\nfind: locate obj1 via camera\nexpect find succeeds\n",
    )
    .expect("task");
    let json = dir.join("locate.json");
    let run = sigmatask(&[
        "run",
        task.to_str().expect("utf-8"),
        "--cell",
        remote.to_str().expect("utf-8"),
        "--json",
        json.to_str().expect("utf-8"),
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("the Python mock cell"), "{stdout}");
    let trace: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("trace")).expect("JSON");
    let nees = trace["steps"][0]["parts"]["obj1"]["nees"]
        .as_f64()
        .expect("NEES from the mock's truth");
    assert!(nees.is_finite() && nees < 30.0, "NEES {nees}");

    let mut cell = RemoteCell::connect_to(
        &mock.address,
        "py-token-0123456789",
        None,
        Duration::from_secs(5),
    )
    .expect("a session");
    let part = PartGeometry {
        name: "obj1".to_string(),
        size: nalgebra::Vector3::new(0.02, 0.05, 0.11),
        fixed: false,
        features: Vec::new(),
        mesh: None,
    };
    cell.prepare(std::slice::from_ref(&part)).expect("prepared");
    let truth = cell
        .truth()
        .expect("served")
        .part_in_base("obj1")
        .expect("the part's pose");
    let over = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(truth.translation.x, truth.translation.y, 0.3),
        nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::x_axis(),
            std::f64::consts::PI,
        ),
    );
    let cancel = CancelToken::new();
    cell.move_to(&over, 0.2, &cancel).expect("moves");
    let motion = GuardedMove {
        direction: -nalgebra::Vector3::z_axis(),
        travel: 0.3,
        speed: 0.01,
        stop: StopCondition::ForceAbove { newtons: 5.0 },
    };
    match cell.guarded_move(&motion, &cancel).expect("a guarded move") {
        GuardedOutcome::Contact { base_from_tool, .. } => {
            let z = base_from_tool.translation.z;
            assert!(
                (z - 0.11).abs() < 0.001,
                "stopped at z = {z} on a 110 mm part"
            );
        }
        other => panic!("no contact: {other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A hook that notes when compliant paths start and end.
#[derive(Clone, Default)]
struct Watch(Arc<Mutex<Vec<(&'static str, Instant)>>>);

impl Intercept for Watch {
    fn before(&mut self, call: &Call<'_>) -> Result<(), CellError> {
        if matches!(call, Call::FollowCompliant { .. }) {
            self.0.lock().expect("lock").push(("start", Instant::now()));
        }
        Ok(())
    }

    fn after(&mut self, call: &Call<'_>, _now: f64, reply: Reply<'_>) {
        if matches!(call, Call::FollowCompliant { .. }) {
            let what = if reply.is_err() { "stopped" } else { "ended" };
            self.0.lock().expect("lock").push((what, Instant::now()));
        }
    }
}

/// A cell whose compliant path never ends by itself.
struct Endless {
    now: f64,
}

impl Cell for Endless {
    fn name(&self) -> &str {
        "endless"
    }

    fn now(&self) -> f64 {
        self.now
    }

    fn observe(
        &mut self,
        _: &str,
        _: &PartGeometry,
        _: Option<&nalgebra::Isometry3<f64>>,
    ) -> Result<sigmatask::cell::Observation, CellError> {
        Err(CellError::Device {
            message: "no camera".to_string(),
        })
    }

    fn follow_compliant(
        &mut self,
        _: &CompliantPath,
        _: &StopCondition,
        cancel: &CancelToken,
    ) -> Result<PathOutcome, CellError> {
        while !cancel.is_cancelled() {
            std::thread::sleep(Duration::from_micros(200));
            self.now += 2e-4;
        }
        Err(CellError::Cancelled)
    }
}

fn serve_in_process(
    open: Arc<Opener>,
    options: ServeOptions,
) -> (Running, Arc<Mutex<Vec<String>>>) {
    let log = Arc::new(Mutex::new(Vec::new()));
    let sink = log.clone();
    let server = Server::bind(
        "127.0.0.1:0",
        options,
        open,
        Arc::new(move |m: &str| sink.lock().expect("lock").push(m.to_string())),
    )
    .expect("binds");
    (server.spawn().expect("serves"), log)
}

fn watched_endless(watch: &Watch) -> Arc<Opener> {
    let watch = watch.clone();
    Arc::new(move |_: &SessionStart| {
        let cell: Box<dyn Cell> = Box::new(Intercepted::with_hook(
            Box::new(Endless { now: 0.0 }) as Box<dyn Cell>,
            watch.clone(),
        ));
        Ok((cell, CellDescription::builtin()))
    })
}

/// A raw protocol client.
struct Raw {
    stream: TcpStream,
    lines: BufReader<TcpStream>,
}

impl Raw {
    fn connect(address: &str) -> Raw {
        let stream = TcpStream::connect(address).expect("connects");
        stream
            .set_read_timeout(Some(Duration::from_secs(10)))
            .expect("timeout");
        let lines = BufReader::new(stream.try_clone().expect("clone"));
        Raw { stream, lines }
    }

    fn send(&mut self, line: &str) {
        self.try_send(line).expect("sends");
    }

    fn try_send(&mut self, line: &str) -> std::io::Result<()> {
        self.stream.write_all(format!("{line}\n").as_bytes())
    }

    /// The answer to a first line, asking again while the server is still
    /// closing the last session.
    fn first_answer(address: &str, line: &str) -> protocol::Reply {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let mut raw = Raw::connect(address);
            raw.send(line);
            let reply = raw.read().expect("an answer");
            match &reply.error {
                Some(error)
                    if error.to_string().contains(protocol::BUSY) && Instant::now() < deadline =>
                {
                    std::thread::sleep(Duration::from_millis(10));
                }
                _ => return reply,
            }
        }
    }

    fn read(&mut self) -> Option<protocol::Reply> {
        let mut line = String::new();
        match self.lines.read_line(&mut line) {
            Ok(0) | Err(_) => None,
            Ok(_) => Some(serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"))),
        }
    }

    /// A session, asking again while the server is still closing the last.
    fn session(address: &str, token: &str) -> Raw {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let mut raw = Raw::connect(address);
            let reply = raw.hello(token);
            match &reply.error {
                None => return raw,
                Some(error)
                    if error.to_string().contains(protocol::BUSY) && Instant::now() < deadline =>
                {
                    std::thread::sleep(Duration::from_millis(10));
                }
                Some(error) => panic!("refused: {error}"),
            }
        }
    }

    fn hello(&mut self, token: &str) -> protocol::Reply {
        self.send(&format!(
            r#"{{"id":0,"op":"hello","args":{{"protocol":1,"token":"{token}"}}}}"#
        ));
        self.read().expect("an answer to hello")
    }
}

const PATH: &str = r#"{"id":2,"op":"follow_compliant","args":{"path":{"waypoints_m":[[0.5,0.0,0.1]],"speed_m_s":0.002,"press_force_n":10.0,"press_axis":[0,0,-1]},"stop":{"kind":"timeout","seconds":60}}}"#;

fn wait_for(watch: &Watch, what: &str) -> Instant {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some((_, at)) = watch
            .0
            .lock()
            .expect("lock")
            .iter()
            .find(|(w, _)| *w == what)
        {
            return *at;
        }
        assert!(Instant::now() < deadline, "no `{what}` within 10 s");
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn a_lapsed_heartbeat_stops_the_motion_within_250_ms_and_the_next_session_starts_unprepared() {
    let watch = Watch::default();
    let (server, log) = serve_in_process(watched_endless(&watch), ServeOptions::default());
    let address = server.address().to_string();
    let mut raw = Raw::connect(&address);
    assert!(raw.hello("").error.is_none());
    raw.send(r#"{"id":1,"op":"prepare","args":{"parts":[]}}"#);
    assert!(raw.read().expect("prepared").error.is_none());
    raw.send(PATH);
    wait_for(&watch, "start");
    for _ in 0..4 {
        std::thread::sleep(Duration::from_millis(50));
        raw.send(r#"{"op":"heartbeat"}"#);
    }
    let last_heartbeat = Instant::now();
    let stopped = wait_for(&watch, "stopped");
    let after = stopped.duration_since(last_heartbeat);
    println!("the compliant path stopped {after:?} after the last heartbeat");
    assert!(
        after <= Duration::from_millis(250),
        "stopped {after:?} after the last heartbeat"
    );
    assert!(
        after >= Duration::from_millis(150),
        "not before the lease: {after:?}"
    );
    assert!(raw.read().is_none(), "the server closes a lapsed session");
    std::thread::sleep(Duration::from_millis(50));
    assert!(
        log.lock()
            .expect("lock")
            .iter()
            .any(|m| m.contains("heartbeat lapsed")),
        "{:?}",
        log.lock().expect("lock")
    );
    let mut next = Raw::session(&address, "");
    next.send(PATH);
    let refused = next.read().expect("an answer").error.expect("refused");
    assert!(refused.to_string().contains("not prepared"), "{refused}");
}

#[test]
fn killing_the_client_during_a_compliant_path_stops_the_motion_at_once() {
    let watch = Watch::default();
    let served = CellDescription::load(&root().join("tasks/cells/vs060.toml")).expect("vs060");
    let open: Arc<Opener> = {
        let watch = watch.clone();
        Arc::new(move |start: &SessionStart| {
            let sim = cell::open(&served, start.seed.unwrap_or(0)).map_err(|e| e.to_string())?;
            let cell: Box<dyn Cell> = Box::new(Intercepted::with_hook(sim, watch.clone()));
            Ok((cell, served.clone()))
        })
    };
    let (server, log) = serve_in_process(open, ServeOptions::default());
    let dir = scratch("kill");
    let remote = remote_file(&dir, &server.address().to_string(), None);
    let mut client = Command::new(env!("CARGO_BIN_EXE_sigmatask"))
        .args(["run", "tasks/single_pin.task", "--seed", "3", "--cell"])
        .arg(&remote)
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the client starts");
    wait_for(&watch, "start");
    std::thread::sleep(Duration::from_millis(20));
    let killed = Instant::now();
    client.kill().expect("SIGKILL");
    let _ = client.wait();
    let stopped = wait_for(&watch, "stopped");
    let after = stopped.saturating_duration_since(killed);
    println!("the compliant path stopped {after:?} after the client was killed");
    assert!(
        after < Duration::from_millis(250),
        "the path stopped {after:?} after the kill"
    );
    std::thread::sleep(Duration::from_millis(50));
    let log = log.lock().expect("lock").join("\n");
    assert!(log.contains("the client closed the connection"), "{log}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn refusals_are_clear_errors_and_the_server_serves_on() {
    let watch = Watch::default();
    let options = ServeOptions {
        token: "right-token".to_string(),
        ..ServeOptions::default()
    };
    let (server, _log) = serve_in_process(watched_endless(&watch), options);
    let address = server.address().to_string();

    let mut wrong = Raw::connect(&address);
    let refused = wrong.hello("wrong-token").error.expect("refused");
    assert_eq!(
        refused,
        CellError::Protocol {
            message: "wrong token".to_string()
        }
    );
    assert!(wrong.read().is_none(), "closed after a wrong token");

    let refused = Raw::first_answer(&address, r#"{"id":3,"op":"tool_pose"}"#)
        .error
        .expect("refused");
    assert!(refused.to_string().contains("must be `hello`"), "{refused}");

    let mut raw = Raw::session(&address, "right-token");
    let mut busy = Raw::connect(&address);
    let refused = busy.read().expect("an answer").error.expect("busy");
    assert!(
        refused
            .to_string()
            .contains("busy: another session is active"),
        "{refused}"
    );

    raw.send("{this is not json");
    let reply = raw.read().expect("an answer");
    assert!(
        reply
            .error
            .expect("malformed")
            .to_string()
            .contains("not a JSON object")
    );
    raw.send(r#"{"id":4,"op":"teleport","args":{}}"#);
    let reply = raw.read().expect("an answer");
    assert_eq!(reply.id, Some(4));
    assert!(
        reply
            .error
            .expect("unknown")
            .to_string()
            .contains("unknown op `teleport`")
    );
    raw.send(&"x".repeat(protocol::MAX_REQUEST_BYTES + 100));
    let reply = raw.read().expect("an answer");
    assert!(
        reply
            .error
            .expect("oversized")
            .to_string()
            .contains("longer than")
    );
    raw.send(r#"{"id":5,"op":"move_to","args":{"speed_m_s":0.1}}"#);
    let reply = raw.read().expect("an answer");
    assert!(
        reply
            .error
            .expect("bad args")
            .to_string()
            .contains("base_from_tool")
    );
    raw.send(r#"{"id":6,"op":"prepare","args":{"parts":[]}}"#);
    assert!(
        raw.read().expect("prepared").error.is_none(),
        "the session went on"
    );
    raw.send(r#"{"id":7,"op":"move_to","args":{"base_from_tool":{"xyz_m":[0.5,0,0.3],"quat_wxyz":[0,1,0,0]},"speed_m_s":3.0}}"#);
    let reply = raw.read().expect("an answer");
    assert!(
        matches!(reply.error, Some(CellError::SpeedLimit { commanded, .. }) if commanded == 3.0)
    );
}

#[test]
fn run_against_a_server_that_refuses_its_token_exits_2_before_anything_moves() {
    let opened = Arc::new(Mutex::new(0usize));
    let open: Arc<Opener> = {
        let opened = opened.clone();
        Arc::new(move |_: &SessionStart| {
            *opened.lock().expect("lock") += 1;
            Ok((
                Box::new(ScriptedCell::new()) as Box<dyn Cell>,
                CellDescription::builtin(),
            ))
        })
    };
    let options = ServeOptions {
        token: "the-right-one".to_string(),
        ..ServeOptions::default()
    };
    let (server, _log) = serve_in_process(open, options);
    let dir = scratch("token");
    let remote = remote_file(
        &dir,
        &server.address().to_string(),
        Some("not-the-right-one"),
    );
    let run = sigmatask(&[
        "run",
        "tasks/single_pin.task",
        "--cell",
        remote.to_str().expect("utf-8"),
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert_eq!(run.status.code(), Some(2), "{stdout}");
    assert!(
        stdout.contains("refused the session: wrong token"),
        "{stdout}"
    );
    assert_eq!(*opened.lock().expect("lock"), 0, "no cell was opened");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A small deterministic generator (xorshift).
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

fn seeds() -> Vec<String> {
    let pose = r#"{"xyz_m":[0.5,0.0,0.3],"quat_wxyz":[0,1,0,0]}"#;
    let part = r#"{"name":"obj1","size_m":[0.02,0.05,0.11],"fixed":false,"features":[{"name":"h1","shape":"hole","position_m":[0,0,-0.055],"radius_m":0.0045,"length_m":0.03}]}"#;
    vec![
        format!(r#"{{"id":1,"op":"prepare","args":{{"parts":[{part}]}}}}"#),
        format!(r#"{{"id":2,"op":"observe","args":{{"camera":"camera","part":{part},"hint":{pose}}}}}"#),
        format!(r#"{{"id":3,"op":"move_to","args":{{"base_from_tool":{pose},"speed_m_s":0.1}}}}"#),
        r#"{"id":4,"op":"guarded_move","args":{"motion":{"direction":[0,0,-1],"travel_m":0.05,"speed_m_s":0.01,"stop":{"kind":"any","of":[{"kind":"force_above","newtons":5},{"kind":"timeout","seconds":9}]}}}}"#.to_string(),
        r#"{"id":5,"op":"follow_compliant","args":{"path":{"waypoints_m":[[0.5,0,0.1],[0.51,0,0.1]],"speed_m_s":0.002,"press_force_n":10,"press_axis":[0,0,-1]},"stop":{"kind":"depth_drop","metres":0.001}}}"#.to_string(),
        r#"{"id":6,"op":"close_gripper","args":{"speed_m_s":0.02,"force_n":40}}"#.to_string(),
        r#"{"id":7,"op":"open_gripper","args":{"width_m":0.08}}"#.to_string(),
        r#"{"id":8,"op":"deploy_probe","args":{"deployed":true}}"#.to_string(),
        r#"{"id":9,"op":"calibration_stations","args":{"camera":"camera","n":3}}"#.to_string(),
        r#"{"id":10,"op":"truth","args":{"of":"part_in_base","name":"obj1"}}"#.to_string(),
        r#"{"id":11,"op":"tool_pose"}"#.to_string(),
        r#"{"op":"cancel","args":{"id":3}}"#.to_string(),
        r#"{"op":"heartbeat"}"#.to_string(),
        r#"{"id":0,"op":"hello","args":{"protocol":1,"token":""}}"#.to_string(),
    ]
}

fn mutate(noise: &mut Noise, line: &str) -> String {
    const BYTES: &[u8] = b"{}[]\":,0123456789.-+eE nulltruefalse\\\x00\xff";
    let mut bytes = line.as_bytes().to_vec();
    for _ in 0..=noise.below(6) {
        if bytes.is_empty() {
            break;
        }
        let at = noise.below(bytes.len());
        match noise.below(4) {
            0 => bytes[at] = BYTES[noise.below(BYTES.len())],
            1 => {
                bytes.remove(at);
            }
            2 => bytes.insert(at, BYTES[noise.below(BYTES.len())]),
            _ => {
                let end = (at + noise.below(40)).min(bytes.len());
                let copy = bytes[at..end].to_vec();
                let to = noise.below(bytes.len());
                bytes.splice(to..to, copy);
            }
        }
    }
    String::from_utf8_lossy(&bytes).replace('\n', " ")
}

#[test]
fn ten_thousand_random_and_mutated_messages_never_panic_the_server() {
    let cell = Box::new(ScriptedCell::new());
    let mut harness = Harness::new(cell, &CellDescription::builtin(), ServeOptions::default());
    let seeds = seeds();
    let mut noise = Noise(0x9e37_79b9_7f4a_7c15);
    let mut answered = 0;
    for i in 0..10_000 {
        let line = if i % 10 == 0 {
            let n = noise.below(200);
            (0..n)
                .map(|_| (noise.below(95) as u8 + 32) as char)
                .collect()
        } else {
            let pick = noise.below(seeds.len());
            mutate(&mut noise, &seeds[pick])
        };
        if let Some(reply) = harness.answer(&line) {
            let reply: protocol::Reply =
                serde_json::from_str(reply.trim_end()).unwrap_or_else(|e| panic!("{e}: {reply}"));
            assert!(reply.ok.is_some() != reply.error.is_some() || reply.ok.is_none());
            answered += 1;
        }
    }
    assert!(answered > 9_000, "{answered} answered");
    // And through a socket: mutated hellos never take the server down.
    let (server, _log) = serve_in_process(
        Arc::new(|_: &SessionStart| {
            Ok((
                Box::new(ScriptedCell::new()) as Box<dyn Cell>,
                CellDescription::builtin(),
            ))
        }),
        ServeOptions::default(),
    );
    let address = server.address().to_string();
    let hello = seeds.last().expect("hello").clone();
    for _ in 0..100 {
        let mut raw = Raw::connect(&address);
        let _ = raw.try_send(&mutate(&mut noise, &hello));
        let mut rest = String::new();
        let _ = raw.lines.read_to_string(&mut rest);
    }
    let mut cell =
        RemoteCell::connect_to(&address, "", None, Duration::from_secs(5)).expect("serves on");
    cell.prepare(&[]).expect("prepared");
}

#[test]
fn every_op_of_the_cell_trait_has_a_message() {
    let ops: Vec<&str> = Op::NAMES.to_vec();
    for op in [
        "prepare",
        "observe",
        "calibration_stations",
        "move_to",
        "guarded_move",
        "follow_compliant",
        "tool_pose",
        "open_gripper",
        "close_gripper",
        "deploy_probe",
    ] {
        assert!(ops.contains(&op), "{op}");
    }
}

#[test]
fn the_protocol_schema_in_docs_is_the_one_the_types_generate() {
    let path = root().join("docs/cell-protocol.schema.json");
    let generated = protocol::json_schema();
    if std::env::var_os("SIGMATASK_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("writes");
    }
    let stored = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        stored == generated,
        "docs/cell-protocol.schema.json is stale: run `SIGMATASK_BLESS=1 cargo test --test remote`"
    );
}

#[test]
fn a_lost_connection_ends_the_run_with_a_link_fault_and_nothing_is_replayed() {
    // A server that answers hello and prepare, then drops the connection on
    // the next request; it counts the connections it is offered.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("binds");
    let address = listener.local_addr().expect("address").to_string();
    let connections = Arc::new(Mutex::new(0usize));
    let counted = connections.clone();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(stream) = stream else { return };
            *counted.lock().expect("lock") += 1;
            let mut lines = BufReader::new(stream.try_clone().expect("clone"));
            let mut writer = stream;
            let mut line = String::new();
            let welcome = protocol::Welcome {
                protocol: protocol::VERSION,
                server: "dropping".to_string(),
                session: 1,
                capabilities: protocol::Capabilities {
                    cameras: vec!["camera".to_string()],
                    gripper: true,
                    probe: true,
                    limits: protocol::WireLimits {
                        max_force_n: 40.0,
                        max_speed_m_s: 0.25,
                        max_search_radius_m: 0.03,
                    },
                    control_rate_hz: 500.0,
                    force_sigma_n: 0.025,
                    clock: protocol::Clock::Simulated,
                    truth: false,
                    heartbeat_ms: 50,
                    lease_ms: 200,
                    max_request_bytes: protocol::MAX_REQUEST_BYTES,
                },
                cell: CellDescription::builtin(),
            };
            let mut answered = 0;
            while lines.read_line(&mut line).is_ok_and(|n| n > 0) {
                let (id, op) = protocol::parse_request(line.trim());
                line.clear();
                let reply = match op {
                    Ok(Op::Hello(_)) => serde_json::to_value(&welcome).expect("JSON"),
                    Ok(Op::Heartbeat | Op::Cancel { .. }) => continue,
                    Ok(Op::Prepare { .. }) => serde_json::Value::Null,
                    _ => break, // drop the connection mid-run
                };
                answered += 1;
                let _ = writer.write_all(protocol::Reply::line(id, Ok(reply), 0.0).as_bytes());
            }
            assert!(answered >= 2);
        }
    });
    let mut cell =
        RemoteCell::connect_to(&address, "", None, Duration::from_secs(5)).expect("a session");
    let path = root().join("tasks/perception.task");
    let compiled = sigmatask::compile(&std::fs::read_to_string(&path).expect("task"), Some(&path));
    let run = compiled
        .run(&mut cell, &sigmatask::ExecConfig::default())
        .expect("runs to its end");
    assert_eq!(run.trace.outcome, sigmatask::RunOutcome::StepFailed);
    let last = run.trace.steps.last().expect("the partial trace");
    assert!(
        matches!(
            &last.outcome,
            sigmatask::StepOutcome::CellFault {
                error: CellError::Link { .. }
            }
        ),
        "{:?}",
        last.outcome
    );
    assert!(cell.lost().is_some());
    assert!(
        matches!(cell.tool_pose(), Err(CellError::Link { .. })),
        "nothing is sent after a loss"
    );
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(
        *connections.lock().expect("lock"),
        1,
        "the client never reconnected"
    );
}
