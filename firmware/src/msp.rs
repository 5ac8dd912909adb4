//! The firmware's own report of itself over MSP (v1, on UART1, TCP 5761): `MSP_STATUS`, asked
//! now and then and read without blocking, so that the recordings carry the arming state the
//! firmware is in (not the one the pilot's switch asks for) and its own PID cycle time.

use std::io::{Read, Write};
use std::net::TcpStream;

/// `MSP_STATUS` (`msp_protocol.h`).
const MSP_STATUS: u8 = 101;
/// A v1 request: `$M<`, no payload, the command, its checksum (size XOR command).
const REQUEST: [u8; 6] = [b'$', b'M', b'<', 0, MSP_STATUS, MSP_STATUS];
/// The most bytes a reply is let pile up to before the oldest are dropped.
const MAX_PENDING: usize = 4096;

/// What `MSP_STATUS` says.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FcStatus {
    /// The PID task's last cycle, µs (its own clock).
    pub pid_cycle_us: u16,
    /// The active boxes' flags: bit 0 ARM (box 0 is always first), bit 1 ANGLE when active.
    pub mode_flags: u32,
    /// Why it will not arm now (`armingDisableFlags_e` bits), 0 when it may.
    pub arming_disable_flags: u32,
}

impl FcStatus {
    /// Armed.
    pub fn armed(&self) -> bool {
        self.mode_flags & 1 != 0
    }

    /// In ANGLE mode (box 1, ANGLE, is the second active box when it is configured).
    pub fn angle(&self) -> bool {
        self.mode_flags & 2 != 0
    }
}

/// An MSP client on the firmware's UART1.
pub struct Msp {
    tcp: TcpStream,
    pending: Vec<u8>,
}

impl Msp {
    /// Connects to the firmware's UART1 on `port`.
    pub fn connect(port: u16) -> std::io::Result<Self> {
        let tcp = TcpStream::connect(("127.0.0.1", port))?;
        tcp.set_nonblocking(true)?;
        tcp.set_nodelay(true)?;
        Ok(Self { tcp, pending: Vec::new() })
    }

    /// Asks for the status (the answer is read by a later [`Self::poll`]).
    pub fn ask(&mut self) -> std::io::Result<()> {
        match self.tcp.write(&REQUEST) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(()),
            Err(e) => Err(e),
        }
    }

    /// The newest complete status among what has arrived, if any.
    pub fn poll(&mut self) -> std::io::Result<Option<FcStatus>> {
        let mut buf = [0u8; 1024];
        loop {
            match self.tcp.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => self.pending.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => return Err(e),
            }
        }
        if self.pending.len() > MAX_PENDING {
            self.pending.drain(..self.pending.len() - MAX_PENDING);
        }
        let (newest, used) = parse(&self.pending);
        self.pending.drain(..used);
        Ok(newest)
    }
}

/// The newest `MSP_STATUS` reply in `bytes`, and how many bytes were consumed (whole frames and
/// noise; an incomplete frame at the end is left).
pub fn parse(bytes: &[u8]) -> (Option<FcStatus>, usize) {
    let (mut newest, mut at) = (None, 0);
    while let Some(start) = bytes[at..].windows(3).position(|w| w == b"$M>").map(|p| at + p) {
        let Some(&size) = bytes.get(start + 3) else { return (newest, start) };
        let end = start + 6 + usize::from(size);
        if bytes.len() < end {
            return (newest, start);
        }
        let (cmd, payload) = (bytes[start + 4], &bytes[start + 5..end - 1]);
        let checksum = payload.iter().fold(size ^ cmd, |c, b| c ^ b);
        if checksum == bytes[end - 1] && cmd == MSP_STATUS {
            newest = decode_status(payload).or(newest);
        }
        at = end;
    }
    (newest, bytes.len().saturating_sub(2).max(at))
}

/// `MSP_STATUS`'s payload (`msp.c`): cycle time u16, I2C errors u16, sensors u16, the first 32
/// mode flags, the profile u8, the load u16, u16, the count of further flag bytes and those
/// bytes, the count of arming-disable flags u8 and the flags u32.
fn decode_status(p: &[u8]) -> Option<FcStatus> {
    let u16_at = |i: usize| Some(u16::from_le_bytes([*p.get(i)?, *p.get(i + 1)?]));
    let u32_at = |i: usize| Some(u32::from_le_bytes([*p.get(i)?, *p.get(i + 1)?, *p.get(i + 2)?, *p.get(i + 3)?]));
    let extra = usize::from(*p.get(15)?);
    Some(FcStatus { pid_cycle_us: u16_at(0)?, mode_flags: u32_at(6)?, arming_disable_flags: u32_at(16 + extra + 1)? })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(cmd: u8, payload: &[u8]) -> Vec<u8> {
        let size = payload.len() as u8;
        let mut f = vec![b'$', b'M', b'>', size, cmd];
        f.extend_from_slice(payload);
        f.push(payload.iter().fold(size ^ cmd, |c, b| c ^ b));
        f
    }

    fn status_payload(cycle: u16, flags: u32, disable: u32) -> Vec<u8> {
        let mut p = Vec::new();
        p.extend_from_slice(&cycle.to_le_bytes());
        p.extend_from_slice(&[0, 0, 0x21, 0]);
        p.extend_from_slice(&flags.to_le_bytes());
        p.extend_from_slice(&[0, 0, 0, 0, 0]); // profile, load, gyro cycle
        p.extend_from_slice(&[1, 0xAA]); // one further flag byte
        p.push(25);
        p.extend_from_slice(&disable.to_le_bytes());
        p.push(0);
        p
    }

    #[test]
    fn the_newest_whole_status_is_read_and_a_partial_frame_is_kept() {
        let mut bytes = frame(MSP_STATUS, &status_payload(1000, 0b01, 0));
        bytes.extend(frame(MSP_STATUS, &status_payload(998, 0b11, 0)));
        bytes.extend(frame(108, &[1, 2, 3])); // another command, skipped
        let partial = frame(MSP_STATUS, &status_payload(1, 0, 7));
        bytes.extend_from_slice(&partial[..9]);
        let (s, used) = parse(&bytes);
        let s = s.expect("a status");
        assert_eq!((s.pid_cycle_us, s.armed(), s.angle(), s.arming_disable_flags), (998, true, true, 0));
        assert_eq!(used, bytes.len() - 9, "the partial frame waits for the rest");
    }

    #[test]
    fn a_corrupt_frame_is_skipped_and_the_arming_disable_flags_are_read() {
        let mut bad = frame(MSP_STATUS, &status_payload(1000, 1, 0));
        let last = bad.len() - 1;
        bad[last] ^= 0xFF;
        bad.extend(frame(MSP_STATUS, &status_payload(1000, 0, 1 << 3)));
        let s = parse(&bad).0.expect("the good one");
        assert_eq!((s.armed(), s.arming_disable_flags), (false, 1 << 3));
    }
}
