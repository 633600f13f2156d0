//! A [`Cell`] another process serves over the [cell
//! protocol](super::protocol): `sigmatask serve`, the Python reference
//! server (`python/sigmatask_cell`), or an integrator's own.
//!
//! On the standard library: the calling thread writes a request and reads
//! its reply (with a socket timeout of 20 ms, so that a [`CancelToken`] set
//! meanwhile is forwarded as `cancel` at once); a heartbeat thread sends
//! `heartbeat` at the rate the server asked for. Each call has a deadline
//! from the motion itself (its travel or path at its speed, three times
//! over, plus 10 s; 120 s for a call that is not a motion): past it, or when
//! the connection drops, the link is **lost** for good. The socket is shut,
//! which stops the server's cell at once; this and every later call answer
//! [`CellError::Link`], and nothing is replayed: the run ends with a cell
//! fault and its partial trace.

use super::description::{CellDescription, CellKind, RemoteDescription};
use super::protocol::{
    self, Clock, Hello, LineError, LineReader, Op, Reply, TruthOf, Welcome, Wire,
};
use super::*;
use serde::de::DeserializeOwned;
use serde_json::Value;
use std::io::Write;
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Why a remote cell could not be opened.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConnectError {
    /// No connection could be made.
    #[error("cannot connect to the cell server at {address}: {message}")]
    Unreachable {
        /// The address tried.
        address: String,
        /// Why.
        message: String,
    },
    /// The server refused the session (a wrong token, another session
    /// active, another protocol version).
    #[error("the cell server at {address} refused the session: {message}")]
    Refused {
        /// The address.
        address: String,
        /// What the server said.
        message: String,
    },
    /// The server's answer could not be read, or its facts are not a valid
    /// cell description.
    #[error("the cell server at {address} answered what this client cannot use: {message}")]
    Protocol {
        /// The address.
        address: String,
        /// What is wrong.
        message: String,
    },
    /// The token file could not be read.
    #[error("{0}")]
    Token(String),
}

/// The calling side of the connection.
struct Link {
    writer: Arc<Mutex<TcpStream>>,
    reader: LineReader<TcpStream>,
    next_id: u64,
    /// The cell clock of the last reply, and when it came.
    now_s: f64,
    at: Instant,
    /// The last tool pose known (for a move's deadline).
    tool: Option<Isometry3<f64>>,
    /// Why the link was lost, once it was.
    lost: Option<String>,
}

/// A cell over the protocol.
pub struct RemoteCell {
    name: String,
    address: String,
    welcome: Welcome,
    link: Mutex<Link>,
    beating: Arc<AtomicBool>,
    heartbeat: Option<std::thread::JoinHandle<()>>,
}

/// How often the socket read wakes to look at the cancel token.
const POLL: Duration = Duration::from_millis(20);

/// A deadline's margin beyond the motion's own duration.
const MARGIN: Duration = Duration::from_secs(10);

/// The deadline of a call that is not a motion (prepare, observe, the
/// gripper, the probe).
const CALL_DEADLINE: Duration = Duration::from_secs(120);

impl RemoteCell {
    /// Connects to the server a remote cell file names and opens a session;
    /// `seed` is the run's seed, which a simulated server may draw its
    /// world from.
    pub fn connect(
        remote: &RemoteDescription,
        seed: Option<u64>,
    ) -> Result<RemoteCell, ConnectError> {
        let token = remote.token().map_err(ConnectError::Token)?;
        let timeout = Duration::from_secs_f64(remote.connect_timeout_s);
        let mut cell = RemoteCell::connect_to(&remote.address, &token, seed, timeout)?;
        if let Some(name) = &remote.name {
            cell.name = name.clone();
        }
        Ok(cell)
    }

    /// Connects to `address` with `token` (empty for none). A server busy
    /// with another session is asked again every 20 ms until `timeout`:
    /// the session that checked the task may still be closing.
    pub fn connect_to(
        address: &str,
        token: &str,
        seed: Option<u64>,
        timeout: Duration,
    ) -> Result<RemoteCell, ConnectError> {
        let started = Instant::now();
        loop {
            match RemoteCell::try_connect(address, token, seed, timeout) {
                Err(ConnectError::Refused { message, .. })
                    if message.starts_with(protocol::BUSY) && started.elapsed() < timeout =>
                {
                    std::thread::sleep(POLL);
                }
                other => return other,
            }
        }
    }

    fn try_connect(
        address: &str,
        token: &str,
        seed: Option<u64>,
        timeout: Duration,
    ) -> Result<RemoteCell, ConnectError> {
        let unreachable = |message: String| ConnectError::Unreachable {
            address: address.to_string(),
            message,
        };
        let protocol_error = |message: String| ConnectError::Protocol {
            address: address.to_string(),
            message,
        };
        let target = address
            .to_socket_addrs()
            .map_err(|e| unreachable(e.to_string()))?
            .next()
            .ok_or_else(|| unreachable("the address resolves to nothing".to_string()))?;
        let stream =
            TcpStream::connect_timeout(&target, timeout).map_err(|e| unreachable(e.to_string()))?;
        let _ = stream.set_nodelay(true);
        let read_half = stream.try_clone().map_err(|e| unreachable(e.to_string()))?;
        read_half
            .set_read_timeout(Some(timeout))
            .map_err(|e| unreachable(e.to_string()))?;
        let hello = Op::Hello(Hello {
            protocol: protocol::VERSION,
            token: token.to_string(),
            client: format!("sigmatask {}", env!("CARGO_PKG_VERSION")),
            seed,
        });
        let mut line = serde_json::to_string(&protocol::Request {
            id: Some(0),
            op: &hello,
        })
        .map_err(|e| protocol_error(e.to_string()))?;
        line.push('\n');
        let mut writer = stream;
        writer
            .write_all(line.as_bytes())
            .map_err(|e| unreachable(e.to_string()))?;
        let mut reader = LineReader::new(read_half);
        let answer = reader
            .read_line(protocol::MAX_REPLY_BYTES)
            .map_err(|e| match e {
                LineError::Eof => ConnectError::Refused {
                    address: address.to_string(),
                    message: "the server closed the connection".to_string(),
                },
                other => unreachable(format!("no answer to hello: {other:?}")),
            })?;
        let reply: Reply =
            serde_json::from_str(&answer).map_err(|e| protocol_error(e.to_string()))?;
        if let Some(error) = reply.error {
            return Err(ConnectError::Refused {
                address: address.to_string(),
                message: match error {
                    CellError::Protocol { message } => message,
                    other => other.to_string(),
                },
            });
        }
        let welcome: Welcome = serde_json::from_value(reply.ok.unwrap_or(Value::Null))
            .map_err(|e| protocol_error(format!("its answer to hello: {e}")))?;
        if welcome.protocol != protocol::VERSION {
            return Err(protocol_error(format!(
                "it speaks protocol {}, this client {}",
                welcome.protocol,
                protocol::VERSION
            )));
        }
        let facts = serde_json::to_value(&welcome.cell).unwrap_or(Value::Null);
        CellDescription::from_json(facts, &format!("the facts of the cell at {address}"))
            .map_err(|e| protocol_error(e.to_string()))?;
        reader
            .get_ref()
            .set_read_timeout(Some(POLL))
            .map_err(|e| unreachable(e.to_string()))?;
        let writer = Arc::new(Mutex::new(writer));
        let beating = Arc::new(AtomicBool::new(true));
        let heartbeat = {
            let (writer, beating) = (writer.clone(), beating.clone());
            let every = Duration::from_millis(welcome.capabilities.heartbeat_ms.clamp(5, 1000));
            std::thread::spawn(move || {
                let line = b"{\"op\":\"heartbeat\"}\n";
                while beating.load(Ordering::SeqCst) {
                    std::thread::sleep(every);
                    let mut stream = writer.lock().unwrap_or_else(|e| e.into_inner());
                    if stream.write_all(line).is_err() {
                        return;
                    }
                }
            })
        };
        Ok(RemoteCell {
            name: welcome.cell.name.clone(),
            address: address.to_string(),
            link: Mutex::new(Link {
                writer,
                reader,
                next_id: 1,
                now_s: reply.now_s,
                at: Instant::now(),
                tool: None,
                lost: None,
            }),
            welcome,
            beating,
            heartbeat: Some(heartbeat),
        })
    }

    /// The server's answer to hello: its capabilities and the cell's facts.
    pub fn welcome(&self) -> &Welcome {
        &self.welcome
    }

    /// The cell's facts as a description of kind `remote`.
    pub fn description(&self, remote: &RemoteDescription) -> CellDescription {
        let mut cell = self.welcome.cell.clone();
        cell.kind = CellKind::Remote;
        cell.remote = Some(remote.clone());
        if let Some(name) = &remote.name {
            cell.name = name.clone();
        }
        cell
    }

    /// Why the link was lost, if it was.
    pub fn lost(&self) -> Option<String> {
        self.link().lost.clone()
    }

    fn link(&self) -> std::sync::MutexGuard<'_, Link> {
        self.link.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Sends a request and waits for its reply.
    fn call<T: DeserializeOwned>(
        &self,
        op: &Op,
        deadline: Duration,
        cancel: Option<&CancelToken>,
    ) -> Result<T, CellError> {
        let mut link = self.link();
        if let Some(reason) = &link.lost {
            return Err(CellError::Link {
                message: format!("lost earlier ({reason}); nothing is sent or replayed"),
            });
        }
        let id = link.next_id;
        link.next_id += 1;
        let mut line =
            serde_json::to_string(&protocol::Request { id: Some(id), op }).map_err(|e| {
                CellError::Protocol {
                    message: e.to_string(),
                }
            })?;
        line.push('\n');
        let sent = link
            .writer
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .write_all(line.as_bytes());
        if let Err(error) = sent {
            return Err(lose(
                &mut link,
                format!("sending `{}` failed: {error}", op.name()),
            ));
        }
        let started = Instant::now();
        let mut cancel_sent = false;
        loop {
            match link.reader.read_line(protocol::MAX_REPLY_BYTES) {
                Ok(text) => {
                    let reply: Reply = match serde_json::from_str(&text) {
                        Ok(reply) => reply,
                        Err(error) => {
                            return Err(lose(
                                &mut link,
                                format!("an unreadable reply to `{}`: {error}", op.name()),
                            ));
                        }
                    };
                    if reply.id.is_some() && reply.id != Some(id) {
                        continue;
                    }
                    link.now_s = reply.now_s;
                    link.at = Instant::now();
                    if let Some(error) = reply.error {
                        return Err(error);
                    }
                    if reply.id.is_none() {
                        continue;
                    }
                    return serde_json::from_value(reply.ok.unwrap_or(Value::Null)).map_err(|e| {
                        CellError::Protocol {
                            message: format!("the reply to `{}`: {e}", op.name()),
                        }
                    });
                }
                Err(LineError::Io(error)) if protocol::timed_out(&error) => {}
                Err(LineError::Eof) => {
                    return Err(lose(
                        &mut link,
                        format!("the server closed the connection during `{}`", op.name()),
                    ));
                }
                Err(other) => {
                    return Err(lose(
                        &mut link,
                        format!("reading the reply to `{}`: {other:?}", op.name()),
                    ));
                }
            }
            if let Some(token) = cancel
                && token.is_cancelled()
                && !cancel_sent
            {
                cancel_sent = true;
                let line = format!("{{\"op\":\"cancel\",\"args\":{{\"id\":{id}}}}}\n");
                let _ = link
                    .writer
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .write_all(line.as_bytes());
            }
            if started.elapsed() > deadline {
                return Err(lose(
                    &mut link,
                    format!(
                        "no answer to `{}` within its deadline of {:.1} s",
                        op.name(),
                        deadline.as_secs_f64()
                    ),
                ));
            }
        }
    }

    fn motion_deadline(&self, metres: f64, speed: f64) -> Duration {
        let seconds = if speed > 0.0 && metres.is_finite() {
            3.0 * metres / speed
        } else {
            CALL_DEADLINE.as_secs_f64()
        };
        Duration::from_secs_f64(seconds.min(3600.0)) + MARGIN
    }

    fn remember_tool(&self, pose: Isometry3<f64>) {
        self.link().tool = Some(pose);
    }

    fn wire_call<W: DeserializeOwned, T: Wire<On = W>>(
        &self,
        op: &Op,
        deadline: Duration,
        cancel: Option<&CancelToken>,
    ) -> Result<T, CellError> {
        let on: W = self.call(op, deadline, cancel)?;
        T::from_wire(&on).map_err(|message| CellError::Protocol {
            message: format!("the reply to `{}`: {message}", op.name()),
        })
    }
}

/// Marks the link lost and shuts the socket (the server stops its cell).
fn lose(link: &mut Link, reason: String) -> CellError {
    let _ = link
        .writer
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .shutdown(std::net::Shutdown::Both);
    link.lost = Some(reason.clone());
    CellError::Link { message: reason }
}

impl Drop for RemoteCell {
    fn drop(&mut self) {
        self.beating.store(false, Ordering::SeqCst);
        let _ = self
            .link()
            .writer
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .shutdown(std::net::Shutdown::Both);
        if let Some(thread) = self.heartbeat.take() {
            let _ = thread.join();
        }
    }
}

impl std::fmt::Debug for RemoteCell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RemoteCell")
            .field("name", &self.name)
            .field("address", &self.address)
            .field("session", &self.welcome.session)
            .finish_non_exhaustive()
    }
}

/// The facts of the cell a remote cell file names: a short session that
/// says hello and closes. What the checker checks a task against.
pub fn facts(remote: &RemoteDescription) -> Result<CellDescription, ConnectError> {
    RemoteCell::connect(remote, None).map(|cell| cell.description(remote))
}

impl GroundTruth for RemoteCell {
    fn part_in_base(&self, part: &str) -> Option<Isometry3<f64>> {
        self.truth_of(TruthOf::PartInBase, part)
    }

    fn part_in_gripper(&self, part: &str) -> Option<Isometry3<f64>> {
        self.truth_of(TruthOf::PartInGripper, part)
    }

    fn camera_in_base(&self, camera: &str) -> Option<Isometry3<f64>> {
        self.truth_of(TruthOf::CameraInBase, camera)
    }
}

impl RemoteCell {
    fn truth_of(&self, of: TruthOf, name: &str) -> Option<Isometry3<f64>> {
        let op = Op::Truth {
            of,
            name: name.to_string(),
        };
        let pose: Option<protocol::Pose> = self.call(&op, CALL_DEADLINE, None).ok()?;
        pose.and_then(|p| Isometry3::from_wire(&p).ok())
    }
}

impl Cell for RemoteCell {
    fn name(&self) -> &str {
        &self.name
    }

    fn now(&self) -> f64 {
        let link = self.link();
        match self.welcome.capabilities.clock {
            Clock::Simulated => link.now_s,
            Clock::Wall => link.now_s + link.at.elapsed().as_secs_f64(),
        }
    }

    fn prepare(&mut self, parts: &[PartGeometry]) -> Result<(), CellError> {
        let op = Op::Prepare {
            parts: parts.iter().map(Wire::to_wire).collect(),
        };
        self.call::<Value>(&op, CALL_DEADLINE, None).map(drop)
    }

    fn observe(
        &mut self,
        camera: &str,
        part: &PartGeometry,
        hint: Option<&Isometry3<f64>>,
    ) -> Result<Observation, CellError> {
        let op = Op::Observe {
            camera: camera.to_string(),
            part: part.to_wire(),
            hint: hint.map(Wire::to_wire),
        };
        self.wire_call(&op, CALL_DEADLINE, None)
    }

    fn calibration_stations(&mut self, camera: &str, n: usize) -> Result<Vec<Station>, CellError> {
        let op = Op::CalibrationStations {
            camera: camera.to_string(),
            n,
        };
        let stations: Vec<protocol::WireStation> = self.call(&op, CALL_DEADLINE, None)?;
        stations
            .iter()
            .map(Station::from_wire)
            .collect::<Result<_, _>>()
            .map_err(|message| CellError::Protocol { message })
    }

    fn move_to(
        &mut self,
        base_from_tool: &Isometry3<f64>,
        speed: f64,
        cancel: &CancelToken,
    ) -> Result<(), CellError> {
        let distance = self.link().tool.map_or(f64::INFINITY, |from| {
            (from.translation.vector - base_from_tool.translation.vector).norm()
        });
        let op = Op::MoveTo {
            base_from_tool: base_from_tool.to_wire(),
            speed_m_s: speed,
        };
        let deadline = self.motion_deadline(distance, speed);
        self.call::<Value>(&op, deadline, Some(cancel))?;
        self.remember_tool(*base_from_tool);
        Ok(())
    }

    fn guarded_move(
        &mut self,
        motion: &GuardedMove,
        cancel: &CancelToken,
    ) -> Result<GuardedOutcome, CellError> {
        let op = Op::GuardedMove {
            motion: motion.to_wire(),
        };
        let deadline = self.motion_deadline(motion.travel, motion.speed);
        let outcome: GuardedOutcome = self.wire_call(&op, deadline, Some(cancel))?;
        let (GuardedOutcome::Contact { base_from_tool, .. }
        | GuardedOutcome::NoContact { base_from_tool }) = &outcome;
        self.remember_tool(*base_from_tool);
        Ok(outcome)
    }

    fn follow_compliant(
        &mut self,
        path: &CompliantPath,
        stop: &StopCondition,
        cancel: &CancelToken,
    ) -> Result<PathOutcome, CellError> {
        let length: f64 = path
            .waypoints_in_base
            .windows(2)
            .map(|w| (w[1] - w[0]).norm())
            .sum();
        let op = Op::FollowCompliant {
            path: path.to_wire(),
            stop: stop.to_wire(),
        };
        let deadline = self.motion_deadline(length + 0.05, path.speed);
        let outcome: PathOutcome = self.wire_call(&op, deadline, Some(cancel))?;
        let (PathOutcome::Stopped { base_from_tool, .. }
        | PathOutcome::Completed { base_from_tool }) = &outcome;
        self.remember_tool(*base_from_tool);
        Ok(outcome)
    }

    fn tool_pose(&mut self) -> Result<Isometry3<f64>, CellError> {
        let pose: Isometry3<f64> = self.wire_call(&Op::ToolPose, CALL_DEADLINE, None)?;
        self.remember_tool(pose);
        Ok(pose)
    }

    fn open_gripper(&mut self, width: f64) -> Result<(), CellError> {
        let op = Op::OpenGripper { width_m: width };
        self.call::<Value>(&op, CALL_DEADLINE, None).map(drop)
    }

    fn close_gripper(&mut self, speed: f64, force: f64) -> Result<GripOutcome, CellError> {
        let op = Op::CloseGripper {
            speed_m_s: speed,
            force_n: force,
        };
        self.wire_call(&op, CALL_DEADLINE, None)
    }

    fn deploy_probe(&mut self, deployed: bool) -> Result<(), CellError> {
        let op = Op::DeployProbe { deployed };
        self.call::<Value>(&op, CALL_DEADLINE, None).map(drop)
    }

    fn extremes(&self) -> Option<Extremes> {
        self.call::<Option<Extremes>>(&Op::Extremes, CALL_DEADLINE, None)
            .ok()
            .flatten()
    }

    fn truth(&self) -> Option<&dyn GroundTruth> {
        if self.welcome.capabilities.truth {
            Some(self)
        } else {
            None
        }
    }
}
