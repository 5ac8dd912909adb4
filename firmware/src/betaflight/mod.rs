//! Betaflight 4.6.0's SITL on the testbench's clock: the first [`Firmware`] backend.
//!
//! The firmware is built from its source with the patches in `firmware/betaflight/patches/`
//! ([`build`]) and started as a child with one end of a socket pair (`--lockstep-fd`): no UDP,
//! no TCP, so any number run side by side. Its clock is the state packets' time; each packet
//! runs its scheduler until no task is due at that time and gets exactly one reply ([`link`]).
//! Its CLI travels inside the packets (UART1): configuring it is as deterministic as flying it.

pub mod build;
pub mod link;

use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixStream;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::{Firmware, FirmwareError, Imu, Input, Output, RC_CHANNELS};
use link::{Reply, StatePacket, in_flags, out_flags};

/// The plant's rotor `i` (front-left, then clockwise) is entry `MOTOR_OF_ROTOR[i]` of the
/// reply's motors: `sitl.c` sends QUAD X's motors 2, 3, 4, 1 (front-right, rear-left,
/// front-left, rear-right) in that order.
pub const MOTOR_OF_ROTOR: [usize; 4] = [2, 0, 3, 1];
/// The longest a reply may take before the firmware counts as stopped, wall time. Only a hang
/// gets near it: a state packet is served in tens of microseconds.
const REPLY_TIMEOUT: Duration = Duration::from_secs(60);
/// How long an exit (after `save`, or at the end) may take before it is killed, wall time.
const EXIT_TIMEOUT: Duration = Duration::from_secs(10);
/// How long the CLI may take to answer one line, simulated: it is served by the firmware's
/// serial task (100 Hz), after a 100 ms guard when it is entered.
const CLI_ANSWER_US: u64 = 5_000_000;
/// The CLI's prompt, after every answer.
const PROMPT: &str = "\r\n# ";
/// What the CLI says when it refuses a line.
const REFUSALS: [&str; 4] = ["Invalid", "ERROR", "Parse error", "Unknown command"];

/// A running Betaflight SITL and the link to it.
pub struct Betaflight {
    exe: PathBuf,
    dir: PathBuf,
    loop_hz: u32,
    child: Child,
    link: UnixStream,
    seq: u64,
    /// The last state packet's time, µs (each start's link begins again at 0).
    time_us: Option<u64>,
    /// Encoded packets are built here.
    buf: Vec<u8>,
    /// UART1 bytes still to send, and what came back.
    uart_in: std::collections::VecDeque<u8>,
    uart_out: Vec<u8>,
    exited: bool,
    /// Replies that said a task was still due at the pass limit.
    busy_replies: u64,
    /// How long each side polls for the other's packet before it blocks (wall time).
    spin: Duration,
}

impl Betaflight {
    /// The folder it runs in.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Replies that said a task was still due after the pass limit (0 in every run seen).
    pub fn busy_replies(&self) -> u64 {
        self.busy_replies
    }

    fn log(&self) -> PathBuf {
        self.dir.join(LOG)
    }

    fn stopped(&self, reason: String) -> FirmwareError {
        stopped(&self.exe, &self.log(), reason)
    }

    /// One packet out, its reply in (with its UART1 bytes appended to `uart_out`).
    fn round_trip(
        &mut self,
        time_us: u64,
        imu: Option<&Imu>,
        rc: Option<&[u16; RC_CHANNELS]>,
        flags: u32,
    ) -> Result<Reply, FirmwareError> {
        if self.exited {
            return Err(self.stopped("it has exited".into()));
        }
        if let Some(last) = self.time_us
            && time_us < last
        {
            return Err(
                self.stopped(format!("a state at {time_us} us after one at {last} us: its time never goes back"))
            );
        }
        self.time_us = Some(time_us);
        self.seq += 1;
        let n = self.uart_in.len().min(link::UART_IN_MAX);
        let uart: Vec<u8> = self.uart_in.drain(..n).collect();
        let mut packet = StatePacket::new(self.seq, time_us, imu, rc);
        packet.flags |= flags;
        packet.encode(&uart, &mut self.buf);
        if let Err(e) = self.link.write_all(&self.buf) {
            return Err(self.stopped(format!("state packet {} (at {time_us} us) could not be sent: {e}", self.seq)));
        }
        let mut head = [0u8; Reply::BYTES];
        if let Err(e) = self.await_reply(&mut head) {
            let how = match e.kind() {
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut => {
                    format!("no reply in {REPLY_TIMEOUT:?}")
                }
                std::io::ErrorKind::UnexpectedEof => "it closed the link (it exited)".into(),
                _ => e.to_string(),
            };
            return Err(self.stopped(format!("state packet {} (at {time_us} us): {how}", self.seq)));
        }
        let reply = Reply::decode(&head)
            .ok_or_else(|| self.stopped(format!("state packet {}: a reply that is not one", self.seq)))?;
        if reply.seq != self.seq {
            return Err(self.stopped(format!("state packet {} answered as {}", self.seq, reply.seq)));
        }
        let start = self.uart_out.len();
        self.uart_out.resize(start + usize::from(reply.uart_len), 0);
        if let Err(e) = self.link.read_exact(&mut self.uart_out[start..]) {
            return Err(self.stopped(format!("state packet {}: its UART bytes: {e}", self.seq)));
        }
        self.busy_replies += u64::from(reply.flags & out_flags::BUSY != 0);
        if reply.flags & out_flags::EXITING != 0 {
            self.exited = true;
        }
        Ok(reply)
    }

    /// The reply's fixed part: polled for up to the spin time, then blocked on.
    fn await_reply(&mut self, head: &mut [u8; Reply::BYTES]) -> std::io::Result<()> {
        let mut got = 0;
        if !self.spin.is_zero() {
            let until = Instant::now() + self.spin;
            self.link.set_nonblocking(true)?;
            while got < head.len() && Instant::now() < until {
                match self.link.read(&mut head[got..]) {
                    Ok(0) => break,
                    Ok(n) => got += n,
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => {
                        self.link.set_nonblocking(false)?;
                        return Err(e);
                    }
                }
            }
            self.link.set_nonblocking(false)?;
        }
        self.link.read_exact(&mut head[got..])
    }

    /// A still, level vehicle on the ground one loop period after the last state, sticks at
    /// rest, switches low: what it is fed while it is being configured.
    fn keep_alive(&mut self) -> Result<Reply, FirmwareError> {
        let period_us = 1_000_000 / u64::from(self.loop_hz);
        let t = self.time_us.map_or(period_us, |t| t + period_us);
        let mut rest = [1000u16; RC_CHANNELS];
        rest[0] = 1500;
        rest[1] = 1500;
        rest[3] = 1500;
        self.round_trip(t, Some(&Imu::at_rest()), Some(&rest), 0)
    }

    /// Sends `text` to the CLI and feeds the firmware until the answer ends with its prompt (or
    /// it exits): the answer.
    fn cli_line(&mut self, text: &str) -> Result<String, FirmwareError> {
        let start = self.uart_out.len();
        self.uart_in.extend(text.as_bytes());
        let until = self.time_us.unwrap_or(0) + CLI_ANSWER_US;
        loop {
            self.keep_alive()?;
            let answer = String::from_utf8_lossy(&self.uart_out[start..]).into_owned();
            if self.exited || (self.uart_in.is_empty() && answer.ends_with(PROMPT)) {
                return Ok(answer);
            }
            if self.time_us.unwrap_or(0) > until {
                return Err(FirmwareError::Refused {
                    line: text.trim().to_string(),
                    answer: format!("no answer in {} s of its time: {answer:?}", CLI_ANSWER_US / 1_000_000),
                });
            }
        }
    }

    fn wait_exit(&mut self) -> Result<(), FirmwareError> {
        let deadline = Instant::now() + EXIT_TIMEOUT;
        while self.child.try_wait()?.is_none() {
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                return Err(self.stopped(format!("it did not exit in {EXIT_TIMEOUT:?} after its last reply")));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    }
}

/// Its log in its folder (what it prints).
pub const LOG: &str = "betaflight.log";

impl Firmware for Betaflight {
    fn build(cache: &Path, progress: &mut dyn FnMut(&str)) -> Result<PathBuf, FirmwareError> {
        build::build(cache, progress)
    }

    fn start(exe: &Path, dir: &Path, loop_hz: u32) -> Result<Self, FirmwareError> {
        Self::start_spinning(exe, dir, loop_hz, Duration::ZERO)
    }

    /// The lines, then `save` (it writes its EEPROM and exits), then a start on what it saved.
    fn configure(&mut self, lines: &[String]) -> Result<String, FirmwareError> {
        self.configure_lines(lines)
    }

    fn exchange(&mut self, input: &Input) -> Result<Output, FirmwareError> {
        self.exchange_one(input)
    }

    fn finish(&mut self) -> Result<(), FirmwareError> {
        self.finish_link()
    }
}

impl Betaflight {
    /// As [`Firmware::start`], each side polling for the other's packet for up to `spin` of
    /// wall time before it blocks (the run's wait strategy: on a machine with a core to spare a
    /// round trip is then a few microseconds instead of two wake-ups). It changes how soon a
    /// packet is seen, never what is done with it.
    pub fn start_spinning(exe: &Path, dir: &Path, loop_hz: u32, spin: Duration) -> Result<Self, FirmwareError> {
        std::fs::create_dir_all(dir)?;
        let log = dir.join(LOG);
        let out = std::fs::OpenOptions::new().create(true).append(true).open(&log)?;
        let (ours, theirs) = UnixStream::pair()?;
        let fd = theirs.as_raw_fd();
        let mut command = Command::new(exe);
        command.arg(format!("--lockstep-fd={fd}")).arg(format!("--loop-hz={loop_hz}"));
        command.arg(format!("--spin-us={}", spin.as_micros()));
        // The firmware dies with its parent, however the parent ends (a supervisor's SIGKILL
        // runs no destructor), and inherits its end of the link.
        // SAFETY: the closure runs in the child between fork and exec and calls only prctl and
        // fcntl, which are async-signal-safe.
        #[allow(unsafe_code)]
        unsafe {
            command.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 || libc::fcntl(fd, libc::F_SETFD, 0) != 0 {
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
            .map_err(|e| stopped(exe, &log, format!("it could not be started: {e}")))?;
        drop(theirs);
        ours.set_read_timeout(Some(REPLY_TIMEOUT))?;
        Ok(Self {
            exe: exe.to_path_buf(),
            dir: dir.to_path_buf(),
            loop_hz,
            child,
            link: ours,
            seq: 0,
            time_us: None,
            buf: Vec::with_capacity(StatePacket::BYTES + link::UART_IN_MAX),
            uart_in: Default::default(),
            uart_out: Vec::new(),
            exited: false,
            busy_replies: 0,
            spin,
        })
    }

    fn configure_lines(&mut self, lines: &[String]) -> Result<String, FirmwareError> {
        // The CLI is entered 100 ms after a `#` on UART1 (MSP's guard time).
        let mut transcript = self.cli_line("#")?;
        for line in lines.iter().map(String::as_str).chain(["save"]) {
            if self.exited {
                return Err(FirmwareError::Refused {
                    line: line.into(),
                    answer: format!("it exited before it: {transcript}"),
                });
            }
            let answer = self.cli_line(&format!("{line}\n"))?;
            transcript.push_str(&answer);
            if let Some(bad) = REFUSALS.iter().find(|b| answer.contains(*b)) {
                return Err(FirmwareError::Refused { line: line.into(), answer: format!("{bad}: {}", answer.trim()) });
            }
        }
        if !(self.exited && transcript.contains("saving")) {
            return Err(FirmwareError::Refused { line: "save".into(), answer: transcript });
        }
        self.wait_exit()?;
        *self = Self::start_spinning(&self.exe.clone(), &self.dir.clone(), self.loop_hz, self.spin)?;
        Ok(transcript)
    }

    fn exchange_one(&mut self, input: &Input) -> Result<Output, FirmwareError> {
        let reply = self.round_trip(input.time_us, input.imu.as_ref(), input.rc_us.as_ref(), 0)?;
        if self.exited {
            return Err(self.stopped(format!("it exited at {} us (a reboot)", input.time_us)));
        }
        Ok(Output {
            motors: reply.motors.map(f64::from),
            fresh: reply.flags & out_flags::MOTORS != 0,
            state: reply.state(),
        })
    }

    /// SHUTDOWN: it disarms (as by a serial command), writes the end of its blackbox log in its
    /// own time, answers and exits.
    fn finish_link(&mut self) -> Result<(), FirmwareError> {
        if self.exited {
            return Ok(());
        }
        let period_us = 1_000_000 / u64::from(self.loop_hz);
        let t = self.time_us.map_or(period_us, |t| t + period_us);
        self.round_trip(t, None, None, in_flags::SHUTDOWN)?;
        self.wait_exit()
    }
}

impl Drop for Betaflight {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

fn stopped(exe: &Path, log: &Path, reason: String) -> FirmwareError {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.starts_with("[FLASH_")).collect();
    let tail = lines[lines.len().saturating_sub(30)..].join("\n");
    FirmwareError::Stopped { exe: exe.display().to_string(), reason, log: log.display().to_string(), tail }
}
