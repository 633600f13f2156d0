//! Serving a [`Cell`] over the [cell protocol](super::protocol): what
//! `sigmatask serve` runs, and what the tests drive. One session at a time;
//! a second client is told so and closed.
//!
//! Safety lives here, whatever the client does:
//! - every call passes the [`Safety`] layer (limits, prepare first);
//! - stop conditions travel as data and are evaluated by the served cell,
//!   beside the robot;
//! - a watchdog cancels the running motion when no message came for the
//!   lease ([`ServeOptions::lease`], 200 ms by default, checked every 5 ms:
//!   the motion stops within 250 ms of the last heartbeat), and at once when
//!   the connection closes; the session then ends, and the next one starts
//!   unprepared;
//! - the first line must be a `hello` with the right token (compared in
//!   constant time): nothing else is read before it.
//!
//! Threads per session: one reads lines (heartbeats and cancels are handled
//! as they arrive, requests are queued), one is the watchdog, and the
//! session's own thread runs the queued requests on the cell in order.

use super::description::CellDescription;
use super::intercept::Intercepted;
use super::protocol::{
    self, Capabilities, Clock, Hello, LineError, LineReader, Op, Reply, TruthOf, Welcome, Wire,
    WireLimits,
};
use super::safety::Safety;
use super::*;
use serde_json::Value;
use std::io::Write;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::AtomicU64;
use std::sync::{Mutex, mpsc};
use std::time::{Duration, Instant};

/// How a server runs.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// The token a client must present; empty: none (loopback only, which
    /// `sigmatask serve` enforces).
    pub token: String,
    /// Answer `truth` requests (a simulated cell's ground truth, for NEES).
    pub truth: bool,
    /// How often a client must send a heartbeat.
    pub heartbeat: Duration,
    /// How long after the last message a running motion is stopped and the
    /// session ended.
    pub lease: Duration,
    /// How long the hello may take to arrive.
    pub hello_timeout: Duration,
    /// The longest request line read (bytes).
    pub max_request_bytes: usize,
    /// The rate at which the served cell checks stop conditions (Hz), as
    /// reported to clients.
    pub control_rate_hz: f64,
    /// How the served cell's clock runs.
    pub clock: Clock,
}

impl Default for ServeOptions {
    fn default() -> ServeOptions {
        ServeOptions {
            token: String::new(),
            truth: false,
            heartbeat: Duration::from_millis(50),
            lease: Duration::from_millis(200),
            hello_timeout: Duration::from_secs(5),
            max_request_bytes: protocol::MAX_REQUEST_BYTES,
            control_rate_hz: 500.0,
            clock: Clock::Simulated,
        }
    }
}

/// Who opened a session.
#[derive(Debug, Clone)]
pub struct SessionStart {
    /// The session's number, from 1.
    pub number: u64,
    /// The seed the client's hello suggested.
    pub seed: Option<u64>,
    /// The client's name.
    pub client: String,
    /// Where it connects from.
    pub peer: Option<SocketAddr>,
}

/// Opens the cell a session drives, with the facts to show the client.
pub type Opener =
    dyn Fn(&SessionStart) -> Result<(Box<dyn Cell>, CellDescription), String> + Send + Sync;

/// Where a server's messages go (session ends and their reasons).
pub type Log = dyn Fn(&str) + Send + Sync;

/// A bound server.
pub struct Server {
    listener: TcpListener,
    options: Arc<ServeOptions>,
    open: Arc<Opener>,
    log: Arc<Log>,
    busy: Arc<AtomicBool>,
    sessions: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
}

/// A server running on its own thread (for tests and benchmarks); dropping
/// it stops accepting.
pub struct Running {
    address: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Running {
    /// Where it listens.
    pub fn address(&self) -> SocketAddr {
        self.address
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Wake the accept loop.
        let _ = TcpStream::connect_timeout(&self.address, Duration::from_millis(200));
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Server {
    /// Binds `address` (a port of 0 picks a free one).
    pub fn bind(
        address: &str,
        options: ServeOptions,
        open: Arc<Opener>,
        log: Arc<Log>,
    ) -> std::io::Result<Server> {
        Ok(Server {
            listener: TcpListener::bind(address)?,
            options: Arc::new(options),
            open,
            log,
            busy: Arc::new(AtomicBool::new(false)),
            sessions: Arc::new(AtomicU64::new(0)),
            stop: Arc::new(AtomicBool::new(false)),
        })
    }

    /// Where it listens.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Serves until the listener fails.
    pub fn run(self) -> std::io::Result<()> {
        for stream in self.listener.incoming() {
            if self.stop.load(Ordering::SeqCst) {
                return Ok(());
            }
            let Ok(mut stream) = stream else { continue };
            if self.busy.swap(true, Ordering::SeqCst) {
                let peer = stream.peer_addr().ok();
                let line = Reply::line(
                    None,
                    Err(CellError::Protocol {
                        message: format!(
                            "{} another session is active on this cell (one session at a time)",
                            protocol::BUSY
                        ),
                    }),
                    0.0,
                );
                let _ = stream.write_all(line.as_bytes());
                (self.log)(&format!(
                    "refused a connection from {}: another session is active",
                    peer.map_or("?".to_string(), |p| p.to_string())
                ));
                continue;
            }
            let number = self.sessions.fetch_add(1, Ordering::SeqCst) + 1;
            let (options, open, log, busy) = (
                self.options.clone(),
                self.open.clone(),
                self.log.clone(),
                self.busy.clone(),
            );
            std::thread::spawn(move || {
                let peer = stream.peer_addr().ok();
                let reason = session(stream, number, &options, &*open);
                log(&format!(
                    "session {number} ({}) ended: {reason}",
                    peer.map_or("?".to_string(), |p| p.to_string())
                ));
                busy.store(false, Ordering::SeqCst);
            });
        }
        Ok(())
    }

    /// Serves on a thread of its own.
    pub fn spawn(self) -> std::io::Result<Running> {
        let address = self.local_addr()?;
        let stop = self.stop.clone();
        let thread = std::thread::spawn(move || {
            let _ = self.run();
        });
        Ok(Running {
            address,
            stop,
            thread: Some(thread),
        })
    }
}

/// What the session's threads share.
struct Shared {
    /// The request running on the cell, and its token.
    current: Mutex<Option<(u64, CancelToken)>>,
    /// When the last line arrived.
    heard: Mutex<Instant>,
    /// Why the session ended, once it has.
    ended: Mutex<Option<String>>,
}

impl Shared {
    /// Ends the session (the first reason wins) and stops the running call.
    fn end(&self, reason: String) {
        let mut ended = self.ended.lock().unwrap_or_else(|e| e.into_inner());
        if ended.is_none() {
            *ended = Some(reason);
        }
        drop(ended);
        if let Some((_, token)) = &*self.current.lock().unwrap_or_else(|e| e.into_inner()) {
            token.cancel();
        }
    }

    fn is_over(&self) -> bool {
        self.ended
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .is_some()
    }
}

fn write_line(writer: &Mutex<TcpStream>, line: &str) -> std::io::Result<()> {
    let mut stream = writer.lock().unwrap_or_else(|e| e.into_inner());
    stream.write_all(line.as_bytes())
}

fn protocol_error(message: impl Into<String>) -> CellError {
    CellError::Protocol {
        message: message.into(),
    }
}

/// Reads the hello and checks it; on refusal, answers and says why.
fn greet(
    stream: &TcpStream,
    reader: &mut LineReader<TcpStream>,
    options: &ServeOptions,
) -> Result<(u64, Hello), String> {
    let refuse = |id: Option<u64>, message: String| {
        let mut writer = stream;
        let _ = writer.write_all(Reply::line(id, Err(protocol_error(&message)), 0.0).as_bytes());
        Err(message)
    };
    let line = match reader.read_line(protocol::MAX_HELLO_BYTES) {
        Ok(line) => line,
        Err(LineError::Eof) => {
            return Err("the client closed the connection before its hello".to_string());
        }
        Err(LineError::Io(e)) if protocol::timed_out(&e) => {
            return refuse(None, format!("no hello within {:?}", options.hello_timeout));
        }
        Err(LineError::TooLong { limit }) => {
            return refuse(None, format!("the hello is longer than {limit} bytes"));
        }
        Err(other) => return refuse(None, format!("unreadable hello: {other:?}")),
    };
    match protocol::parse_request(&line) {
        (Some(id), Ok(Op::Hello(hello))) => {
            if !protocol::same_token(options.token.as_bytes(), hello.token.as_bytes()) {
                return refuse(Some(id), "wrong token".to_string());
            }
            if hello.protocol != protocol::VERSION {
                return refuse(
                    Some(id),
                    format!(
                        "protocol {} is not spoken here (this server speaks {})",
                        hello.protocol,
                        protocol::VERSION
                    ),
                );
            }
            Ok((id, hello))
        }
        (id, Ok(op)) => refuse(
            id,
            format!("the first message must be `hello`, not `{}`", op.name()),
        ),
        (id, Err(message)) => refuse(id, format!("the first message must be `hello`: {message}")),
    }
}

/// The facts a client sees: the description without what only the
/// simulator may know.
fn facts(cell: &CellDescription, truth: bool) -> CellDescription {
    let mut facts = cell.clone();
    facts.script = None;
    if !truth {
        facts.placements.clear();
    }
    facts
}

/// One session, from the hello to its end; returns why it ended.
fn session(stream: TcpStream, number: u64, options: &ServeOptions, open: &Opener) -> String {
    let _ = stream.set_nodelay(true);
    let Ok(read_half) = stream.try_clone() else {
        return "cannot read the connection".to_string();
    };
    let _ = read_half.set_read_timeout(Some(options.hello_timeout));
    let mut reader = LineReader::new(read_half);
    let (hello_id, hello) = match greet(&stream, &mut reader, options) {
        Ok(greeted) => greeted,
        Err(reason) => return format!("refused: {reason}"),
    };
    let start = SessionStart {
        number,
        seed: hello.seed,
        client: hello.client.clone(),
        peer: stream.peer_addr().ok(),
    };
    let (cell, description) = match open(&start) {
        Ok(opened) => opened,
        Err(message) => {
            let error = CellError::Device {
                message: format!("the server cannot open its cell: {message}"),
            };
            let mut writer = &stream;
            let _ = writer.write_all(Reply::line(Some(hello_id), Err(error), 0.0).as_bytes());
            return format!("the cell could not be opened: {message}");
        }
    };
    let mut cell = Intercepted::with_hook(cell, Safety::new(&description));
    let welcome = Welcome {
        protocol: protocol::VERSION,
        server: format!("sigmatask serve {}", env!("CARGO_PKG_VERSION")),
        session: number,
        capabilities: Capabilities {
            cameras: description.cameras.iter().map(|c| c.name.clone()).collect(),
            gripper: true,
            probe: true,
            limits: WireLimits {
                max_force_n: description.limits.max_force_n,
                max_speed_m_s: description.limits.max_speed_m_s,
                max_search_radius_m: description.limits.max_search_radius_m,
            },
            control_rate_hz: options.control_rate_hz,
            force_sigma_n: description.force_sensor.force_sigma_n,
            clock: options.clock,
            truth: options.truth && cell.truth().is_some(),
            heartbeat_ms: options.heartbeat.as_millis() as u64,
            lease_ms: options.lease.as_millis() as u64,
            max_request_bytes: options.max_request_bytes,
        },
        cell: facts(&description, options.truth),
    };
    let welcome = serde_json::to_value(&welcome).unwrap_or(Value::Null);
    let writer = Arc::new(Mutex::new(stream));
    if write_line(
        &writer,
        &Reply::line(Some(hello_id), Ok(welcome), cell.now()),
    )
    .is_err()
    {
        return "the client closed the connection during the hello".to_string();
    }
    let _ = reader.get_ref().set_read_timeout(None);
    let shared = Arc::new(Shared {
        current: Mutex::new(None),
        heard: Mutex::new(Instant::now()),
        ended: Mutex::new(None),
    });
    let (requests, queue) = mpsc::channel::<(u64, Op)>();
    let listener = {
        let (shared, writer) = (shared.clone(), writer.clone());
        let limit = options.max_request_bytes;
        std::thread::spawn(move || listen(reader, requests, &shared, &writer, limit))
    };
    let watchdog = {
        let (shared, writer, lease) = (shared.clone(), writer.clone(), options.lease);
        std::thread::spawn(move || watch(&shared, &writer, lease))
    };
    let mut served = 0usize;
    while let Ok((id, op)) = queue.recv() {
        let token = CancelToken::new();
        {
            let mut current = shared.current.lock().unwrap_or_else(|e| e.into_inner());
            if shared.is_over() {
                break;
            }
            *current = Some((id, token.clone()));
        }
        let result = execute(&mut cell, &op, &token, options);
        *shared.current.lock().unwrap_or_else(|e| e.into_inner()) = None;
        served += 1;
        if write_line(&writer, &Reply::line(Some(id), result, cell.now())).is_err() {
            shared.end("the client closed the connection".to_string());
        }
        if shared.is_over() {
            break;
        }
    }
    shared.end("the client closed the connection".to_string());
    let _ = writer
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .shutdown(std::net::Shutdown::Both);
    let _ = listener.join();
    let _ = watchdog.join();
    let reason = shared
        .ended
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .take()
        .unwrap_or_default();
    format!("{reason} ({served} requests served)")
}

/// The reading thread: renews the lease on every line, handles heartbeats
/// and cancels at once, answers unreadable lines, queues requests.
fn listen(
    mut reader: LineReader<TcpStream>,
    requests: mpsc::Sender<(u64, Op)>,
    shared: &Shared,
    writer: &Mutex<TcpStream>,
    limit: usize,
) {
    let refuse = |id: Option<u64>, message: String| {
        let _ = write_line(writer, &Reply::line(id, Err(protocol_error(message)), 0.0));
    };
    loop {
        let line = match reader.read_line(limit) {
            Ok(line) => line,
            Err(LineError::TooLong { limit }) => {
                *shared.heard.lock().unwrap_or_else(|e| e.into_inner()) = Instant::now();
                refuse(
                    None,
                    format!("a message longer than {limit} bytes was skipped"),
                );
                continue;
            }
            Err(LineError::NotUtf8) => {
                refuse(None, "a message that is not UTF-8 was skipped".to_string());
                continue;
            }
            Err(LineError::Eof) => {
                shared.end("the client closed the connection".to_string());
                return;
            }
            Err(LineError::Io(error)) => {
                shared.end(format!("the connection failed: {error}"));
                return;
            }
        };
        if shared.is_over() {
            return;
        }
        *shared.heard.lock().unwrap_or_else(|e| e.into_inner()) = Instant::now();
        if line.trim().is_empty() {
            continue;
        }
        match protocol::parse_request(&line) {
            (_, Ok(Op::Heartbeat)) => {}
            (_, Ok(Op::Cancel { id })) => {
                if let Some((running, token)) =
                    &*shared.current.lock().unwrap_or_else(|e| e.into_inner())
                    && *running == id
                {
                    token.cancel();
                }
            }
            (id, Ok(Op::Hello(_))) => refuse(id, "this session has already said hello".to_string()),
            (Some(id), Ok(op)) => {
                if requests.send((id, op)).is_err() {
                    return;
                }
            }
            (id, Ok(op)) => refuse(id, format!("`{}` needs an `id`", op.name())),
            (id, Err(message)) => refuse(id, message),
        }
    }
}

/// The watchdog: ends the session (stopping the running motion) once the
/// lease lapses.
fn watch(shared: &Shared, writer: &Mutex<TcpStream>, lease: Duration) {
    loop {
        std::thread::sleep(Duration::from_millis(5));
        if shared.is_over() {
            return;
        }
        let silent = shared
            .heard
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .elapsed();
        if silent > lease {
            shared.end(format!(
                "the heartbeat lapsed: nothing heard for {} ms (lease {} ms); the motion was stopped",
                silent.as_millis(),
                lease.as_millis()
            ));
            let _ = writer
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .shutdown(std::net::Shutdown::Both);
            return;
        }
    }
}

fn wire<T: Wire>(value: &T) -> Value
where
    T::On: Serialize,
{
    serde_json::to_value(value.to_wire()).unwrap_or(Value::Null)
}

fn bad(message: String) -> CellError {
    protocol_error(message)
}

/// Runs one request on the cell.
fn execute(
    cell: &mut Intercepted<Box<dyn Cell>, Safety>,
    op: &Op,
    cancel: &CancelToken,
    options: &ServeOptions,
) -> Result<Value, CellError> {
    Ok(match op {
        Op::Prepare { parts } => {
            let parts = parts
                .iter()
                .map(PartGeometry::from_wire)
                .collect::<Result<Vec<_>, _>>()
                .map_err(bad)?;
            cell.prepare(&parts)?;
            Value::Null
        }
        Op::Observe { camera, part, hint } => {
            let part = PartGeometry::from_wire(part).map_err(bad)?;
            let hint = hint
                .as_ref()
                .map(Isometry3::from_wire)
                .transpose()
                .map_err(bad)?;
            wire(&cell.observe(camera, &part, hint.as_ref())?)
        }
        Op::CalibrationStations { camera, n } => {
            let stations = cell.calibration_stations(camera, *n)?;
            Value::Array(stations.iter().map(wire).collect())
        }
        Op::MoveTo {
            base_from_tool,
            speed_m_s,
        } => {
            let goal = Isometry3::from_wire(base_from_tool).map_err(bad)?;
            cell.move_to(&goal, *speed_m_s, cancel)?;
            Value::Null
        }
        Op::GuardedMove { motion } => {
            let motion = GuardedMove::from_wire(motion).map_err(bad)?;
            wire(&cell.guarded_move(&motion, cancel)?)
        }
        Op::FollowCompliant { path, stop } => {
            let path = CompliantPath::from_wire(path).map_err(bad)?;
            let stop = StopCondition::from_wire(stop).map_err(bad)?;
            wire(&cell.follow_compliant(&path, &stop, cancel)?)
        }
        Op::ToolPose => wire(&cell.tool_pose()?),
        Op::OpenGripper { width_m } => {
            cell.open_gripper(*width_m)?;
            Value::Null
        }
        Op::CloseGripper { speed_m_s, force_n } => wire(&cell.close_gripper(*speed_m_s, *force_n)?),
        Op::DeployProbe { deployed } => {
            cell.deploy_probe(*deployed)?;
            Value::Null
        }
        Op::Extremes => serde_json::to_value(cell.extremes()).unwrap_or(Value::Null),
        Op::Truth { of, name } => {
            let truth =
                cell.truth()
                    .filter(|_| options.truth)
                    .ok_or_else(|| CellError::NotSupported {
                        capability: "ground truth (a simulated cell served with `--truth`)"
                            .to_string(),
                    })?;
            let pose = match of {
                TruthOf::PartInBase => truth.part_in_base(name),
                TruthOf::PartInGripper => truth.part_in_gripper(name),
                TruthOf::CameraInBase => truth.camera_in_base(name),
            };
            pose.map_or(Value::Null, |p| wire(&p))
        }
        Op::Hello(_) | Op::Heartbeat | Op::Cancel { .. } => {
            return Err(bad(format!("`{}` is not a request to the cell", op.name())));
        }
    })
}

/// The state of one session fed lines directly, without a socket: what
/// the fuzz test drives (every line a peer could send, through the same
/// parsing, safety layer and execution as a served session).
pub struct Harness {
    cell: Intercepted<Box<dyn Cell>, Safety>,
    options: ServeOptions,
}

impl Harness {
    /// A session on `cell` with these facts.
    pub fn new(
        cell: Box<dyn Cell>,
        description: &CellDescription,
        options: ServeOptions,
    ) -> Harness {
        Harness {
            cell: Intercepted::with_hook(cell, Safety::new(description)),
            options,
        }
    }

    /// The reply line to one request line (`None` for a heartbeat or a
    /// cancel, which are not answered).
    pub fn answer(&mut self, line: &str) -> Option<String> {
        if line.len() > self.options.max_request_bytes {
            return Some(Reply::line(
                None,
                Err(protocol_error(
                    "a message longer than the limit was skipped",
                )),
                0.0,
            ));
        }
        let reply = match protocol::parse_request(line) {
            (_, Ok(Op::Heartbeat | Op::Cancel { .. })) => return None,
            (id, Ok(Op::Hello(_))) => (id, Err(protocol_error("already said hello"))),
            (Some(id), Ok(op)) => {
                let result = execute(&mut self.cell, &op, &CancelToken::new(), &self.options);
                (Some(id), result)
            }
            (id, Ok(op)) => (
                id,
                Err(protocol_error(format!("`{}` needs an `id`", op.name()))),
            ),
            (id, Err(message)) => (id, Err(protocol_error(message))),
        };
        Some(Reply::line(reply.0, reply.1, self.cell.now()))
    }
}
