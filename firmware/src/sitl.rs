//! The firmware as a child process, on its fixed ports (`sitl.c`): state in on UDP 9003, RC in
//! on 9004, motor outputs out to 9002, UART1 (MSP and the CLI) on TCP 5761. The ports are fixed,
//! so one firmware runs on a machine at a time.

use std::io::{Read, Write};
use std::net::{TcpStream, UdpSocket};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::protocol::{FdmPacket, RcPacket, decode_motors};

/// Where the firmware listens and sends (`sitl.c`'s `PORT_*` and `serial_tcp.c`'s UART1).
const STATE_PORT: u16 = 9003;
const RC_PORT: u16 = 9004;
const MOTOR_PORT: u16 = 9002;
/// UART1: MSP and the CLI.
pub const CLI_PORT: u16 = 5761;
const HOST: &str = "127.0.0.1";
/// How long a start may take before the firmware counts as failed to start.
const START_TIMEOUT: Duration = Duration::from_secs(20);
/// How long the CLI may take to answer one command (its main loop runs one pass per state
/// packet; the link keeps those coming meanwhile).
const CLI_ANSWER_TIMEOUT: Duration = Duration::from_secs(5);
/// How long a reboot after `save` may take before the old process is stopped.
const REBOOT_GRACE: Duration = Duration::from_secs(2);
/// State packets sent before the CLI is opened, so that the main loop that serves it turns.
const CLI_WARM_UP_PACKETS: usize = 300;
/// The CLI's prompt, after every answer.
const PROMPT: &str = "\r\n# ";

/// What went wrong with the firmware, with what it printed.
#[derive(Debug, thiserror::Error)]
pub enum SitlError {
    /// It could not be started or did not come up.
    #[error("the firmware {exe} did not start: {reason}\n--- its output ({log}) ---\n{output}")]
    Start {
        /// The executable.
        exe: PathBuf,
        /// What happened.
        reason: String,
        /// Its log.
        log: PathBuf,
        /// The log's tail.
        output: String,
    },
    /// A socket failed.
    #[error("the firmware's link: {0}")]
    Io(#[from] std::io::Error),
    /// The CLI refused a command or did not answer.
    #[error("the firmware's CLI: `{command}`: {reason}")]
    Cli {
        /// The command.
        command: String,
        /// What it answered, or that it did not.
        reason: String,
    },
}

/// A running firmware and the sockets to it.
pub struct Sitl {
    exe: PathBuf,
    dir: PathBuf,
    child: Child,
    state: UdpSocket,
    rc: UdpSocket,
    motors: UdpSocket,
    pace: Duration,
    window: Duration,
    next_send: Option<Instant>,
    stats: LinkStats,
}

/// What came back for one state packet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Answer {
    /// Its own answer, within its window.
    OnTime([f32; 4]),
    /// No answer of its own yet, but one to an earlier packet came after that packet's window:
    /// the outputs the firmware drives now.
    Late([f32; 4]),
    /// Nothing new.
    None,
}

impl Answer {
    /// The outputs, if any came.
    pub fn outputs(self) -> Option<[f32; 4]> {
        match self {
            Self::OnTime(m) | Self::Late(m) => Some(m),
            Self::None => None,
        }
    }
}

/// The link's counts: state packets sent, answered within their window, answers that came late,
/// steps skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// State packets sent.
    pub sent: u64,
    /// Answered within their window.
    pub on_time: u64,
    /// Answers that came after their packet's window (taken at the next step).
    pub late: u64,
    /// Steps with no state packet ([`Sitl::skip`]).
    pub skipped: u64,
}

impl Sitl {
    /// Starts `exe` in `dir` (its `eeprom.bin` and `betaflight.log` are there) and waits until its
    /// UART1 listens.
    pub fn start(exe: &Path, dir: &Path) -> Result<Self, SitlError> {
        std::fs::create_dir_all(dir)?;
        let log = dir.join("betaflight.log");
        let bound_before = bound_count(&log);
        let out = std::fs::OpenOptions::new().create(true).append(true).open(&log)?;
        let mut command = Command::new(exe);
        // The firmware dies with the bridge, however the bridge ends (a supervisor's SIGKILL
        // runs no destructor): a firmware left behind would hold the fixed ports.
        // SAFETY: the closure runs in the child between fork and exec and calls only prctl,
        // which is async-signal-safe.
        #[allow(unsafe_code)]
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = command
            .current_dir(dir)
            .stdin(Stdio::null())
            .stdout(out.try_clone()?)
            .stderr(out)
            .spawn()
            .map_err(|e| start_error(exe, &log, e.to_string()))?;
        let motors = UdpSocket::bind((HOST, MOTOR_PORT))?;
        let (state, rc) = (UdpSocket::bind((HOST, 0))?, UdpSocket::bind((HOST, 0))?);
        let mut sitl = Self {
            exe: exe.to_path_buf(),
            dir: dir.to_path_buf(),
            child,
            state,
            rc,
            motors,
            pace: Duration::ZERO,
            window: Duration::from_millis(1),
            next_send: None,
            stats: LinkStats::default(),
        };
        sitl.wait_listening(bound_before)?;
        Ok(sitl)
    }

    fn log(&self) -> PathBuf {
        self.dir.join("betaflight.log")
    }

    /// The firmware says (on its unbuffered stderr, in the log) that its UART1 listens: it is
    /// through its start-up (state packets sent before that can hang it in its own
    /// initialization). A probing connection is no way to tell: the port takes one client.
    fn wait_listening(&mut self, bound_before: usize) -> Result<(), SitlError> {
        let deadline = Instant::now() + START_TIMEOUT;
        loop {
            if let Some(status) = self.child.try_wait()? {
                return Err(start_error(&self.exe, &self.log(), format!("it exited ({status})")));
            }
            if bound_count(&self.log()) > bound_before {
                return Ok(());
            }
            if Instant::now() > deadline {
                return Err(start_error(
                    &self.exe,
                    &self.log(),
                    format!("no UART1 on TCP {CLI_PORT} in {START_TIMEOUT:?}"),
                ));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Sets the link's pace: every state packet goes out `pace` of wall time after the one before
    /// (zero: as soon as it is stepped), and its answer is waited for until the next one is due
    /// (or `window`, with no pace).
    pub fn pace(&mut self, pace: Duration, window: Duration) {
        self.pace = pace;
        self.window = window;
    }

    /// One step: the state and the sticks at `fdm.timestamp_s`, then the newest motor outputs
    /// the firmware has sent, and whether they answer this packet.
    ///
    /// Betaflight's clock is the wall clock scaled by the packets' timestamps (`sitl.c`: the rate
    /// is one packet's simulated interval over its wall interval), and its PID task waits for the
    /// next gyro slot of that clock. An uneven pace feeds on itself: a late answer stretches the
    /// next interval, which slows its clock, which makes the next answer later still. An even pace
    /// keeps its clock at a constant rate, so each packet is answered within one pace.
    pub fn step(&mut self, fdm: &FdmPacket, rc: &RcPacket) -> Result<Answer, SitlError> {
        // Answers that came after their packet's window: the newest is what the firmware drives now.
        let mut late = None;
        self.motors.set_nonblocking(true)?;
        let mut buf = [0u8; 64];
        loop {
            match self.motors.recv(&mut buf) {
                Ok(n) => {
                    if let Some(m) = decode_motors(&buf[..n]) {
                        late = Some(m);
                        self.stats.late += 1;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(e.into()),
            }
        }
        self.motors.set_nonblocking(false)?;
        let now = Instant::now();
        let send_at = match self.next_send {
            Some(at) if at > now => {
                std::thread::sleep(at - now);
                at
            }
            _ => now,
        };
        self.next_send = (!self.pace.is_zero()).then(|| send_at + self.pace);
        self.rc.send_to(&rc.encode(fdm.timestamp_s), (HOST, RC_PORT))?;
        self.state.send_to(&fdm.encode(), (HOST, STATE_PORT))?;
        self.stats.sent += 1;
        let deadline = send_at + if self.pace.is_zero() { self.window } else { self.pace };
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            self.motors.set_read_timeout(Some(left))?;
            match self.motors.recv(&mut buf) {
                Ok(n) => {
                    if let Some(m) = decode_motors(&buf[..n]) {
                        self.stats.on_time += 1;
                        return Ok(Answer::OnTime(m));
                    }
                }
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => break,
                Err(e) => return Err(e.into()),
            }
        }
        Ok(late.map_or(Answer::None, Answer::Late))
    }

    /// No state packet this step (the IMU's sample was lost on its way): the firmware's PID
    /// waits for the next one, and the next goes out one pace later, so that its clock still
    /// sees the simulated time that passed.
    pub fn skip(&mut self) {
        if let Some(at) = &mut self.next_send {
            *at += self.pace;
        }
        self.stats.skipped += 1;
    }

    /// The link's counts so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Runs `commands` in the CLI while `keep_alive` steps the link (the CLI answers from the
    /// firmware's main loop, which runs one pass per state packet); its transcript. A command the
    /// CLI calls invalid or an error fails. Leaving the CLI (or `save`) reboots the firmware.
    pub fn cli(&mut self, commands: &[String], keep_alive: &mut dyn FnMut(&mut Sitl)) -> Result<String, SitlError> {
        // The serial port is served from the main loop: get it turning first.
        for _ in 0..CLI_WARM_UP_PACKETS {
            keep_alive(self);
        }
        let mut tcp = TcpStream::connect((HOST, CLI_PORT))?;
        tcp.set_read_timeout(Some(Duration::from_millis(2)))?;
        let mut transcript = String::new();
        if let Err(e) = tcp.write_all(b"#") {
            let state = self.child.try_wait();
            return Err(start_error(&self.exe, &self.log(), format!("its CLI: {e} (the firmware: {state:?})")));
        }
        self.read_until_prompt(&mut tcp, &mut transcript, "#", keep_alive)?;
        for c in commands {
            if let Err(e) = tcp.write_all(format!("{c}\n").as_bytes()) {
                let state = self.child.try_wait();
                return Err(start_error(
                    &self.exe,
                    &self.log(),
                    format!("its CLI at `{c}`: {e} (the firmware: {state:?}); so far: {transcript:?}"),
                ));
            }
            let start = transcript.len();
            self.read_until_prompt(&mut tcp, &mut transcript, c, keep_alive)?;
            let answer = &transcript[start..];
            for bad in ["Invalid", "ERROR", "Parse error", "Unknown command"] {
                if answer.contains(bad) {
                    return Err(SitlError::Cli { command: c.clone(), reason: answer.trim().to_string() });
                }
            }
        }
        Ok(transcript)
    }

    fn read_until_prompt(
        &mut self,
        tcp: &mut TcpStream,
        transcript: &mut String,
        command: &str,
        keep_alive: &mut dyn FnMut(&mut Sitl),
    ) -> Result<(), SitlError> {
        let deadline = Instant::now() + CLI_ANSWER_TIMEOUT;
        let from = transcript.len();
        let mut buf = [0u8; 4096];
        loop {
            match tcp.read(&mut buf) {
                // Closed: the firmware rebooted (after `save`, or leaving the CLI).
                Ok(0) => return Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => return Ok(()),
                Ok(n) => transcript.push_str(&String::from_utf8_lossy(&buf[..n])),
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
                Err(e) => return Err(e.into()),
            }
            if transcript[from..].ends_with(PROMPT) || transcript[from..].contains("Rebooting") {
                return Ok(());
            }
            if Instant::now() > deadline {
                let reason = format!("no answer in {CLI_ANSWER_TIMEOUT:?}: {:?}", &transcript[from..]);
                return Err(SitlError::Cli { command: command.to_string(), reason });
            }
            keep_alive(self);
        }
    }

    /// Applies `commands` and `save`s them (the firmware writes `eeprom.bin` and exits), then
    /// starts it again on the saved configuration. The transcript.
    pub fn configure(
        mut self,
        commands: &[String],
        keep_alive: &mut dyn FnMut(&mut Sitl),
    ) -> Result<(Self, String), SitlError> {
        let mut all = commands.to_vec();
        all.push("save".into());
        let transcript = self.cli(&all, keep_alive)?;
        if !transcript.contains("saving") {
            return Err(SitlError::Cli { command: "save".into(), reason: format!("no `saving` in {transcript:?}") });
        }
        // It has written its EEPROM and reboots by exiting; its threads do not always let it
        // (seen: about one start in five hangs in `exit`): past a grace time it is stopped.
        let deadline = Instant::now() + REBOOT_GRACE;
        while self.child.try_wait()?.is_none() && Instant::now() < deadline {
            keep_alive(&mut self);
        }
        let (exe, dir) = (self.exe.clone(), self.dir.clone());
        drop(self);
        Ok((Sitl::start(&exe, &dir)?, transcript))
    }

    /// Whether the firmware still runs.
    pub fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// How many times the log says UART1 was bound (`serial_tcp.c`: "bind port 5761 for UART1").
fn bound_count(log: &Path) -> usize {
    let needle = format!("bind port {CLI_PORT} for UART1");
    std::fs::read_to_string(log).map_or(0, |t| t.matches(needle.as_str()).count())
}

fn start_error(exe: &Path, log: &Path, reason: String) -> SitlError {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let tail: Vec<&str> = text.lines().filter(|l| !l.starts_with("[FLASH_")).collect();
    let output = tail[tail.len().saturating_sub(40)..].join("\n");
    SitlError::Start { exe: exe.to_path_buf(), reason, log: log.to_path_buf(), output }
}
