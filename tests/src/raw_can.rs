//! A minimal SocketCAN raw socket on libc: classic CAN frames, receive filters, receive with a
//! deadline. Deliberately independent of io-drivers, so the vcan suite is proven by itself.

use std::ffi::CString;
use std::fmt;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::time::{Duration, Instant};

/// Extended (29-bit) identifier flag of `can_id`.
const EFF_FLAG: u32 = 0x8000_0000;
/// Mask of a 29-bit identifier.
const EFF_MASK: u32 = 0x1FFF_FFFF;
/// Mask of an 11-bit identifier.
const SFF_MASK: u32 = 0x0000_07FF;

/// Errors of [`RawCanSocket`] and [`CanFrame`].
#[derive(Debug, thiserror::Error)]
pub enum RawCanError {
    /// The interface does not exist (or its name is not a valid C string).
    #[error("no CAN interface named {0:?}")]
    NoSuchInterface(String),
    /// A system call failed.
    #[error("{operation} failed: {source}")]
    Os {
        /// What was attempted (`socket(PF_CAN)`, `bind`, `write`, ...).
        operation: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// A frame's fields are out of range.
    #[error("invalid frame: {0}")]
    InvalidFrame(String),
}

fn os_error(operation: &'static str) -> RawCanError {
    RawCanError::Os {
        operation,
        source: std::io::Error::last_os_error(),
    }
}

/// A classic CAN frame (up to 8 data bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanFrame {
    /// Identifier (11 bits, or 29 bits when `extended`), without flag bits.
    pub id: u32,
    /// 29-bit identifier.
    pub extended: bool,
    /// Data length, 0..=8.
    pub len: u8,
    /// Payload; bytes past `len` are zero.
    pub data: [u8; 8],
}

impl CanFrame {
    /// A standard (11-bit) frame.
    pub fn standard(id: u32, payload: &[u8]) -> Result<Self, RawCanError> {
        Self::build(id, false, payload)
    }

    /// An extended (29-bit) frame.
    pub fn extended(id: u32, payload: &[u8]) -> Result<Self, RawCanError> {
        Self::build(id, true, payload)
    }

    fn build(id: u32, extended: bool, payload: &[u8]) -> Result<Self, RawCanError> {
        let id_mask = if extended { EFF_MASK } else { SFF_MASK };
        if id & !id_mask != 0 {
            return Err(RawCanError::InvalidFrame(format!(
                "id {id:#x} does not fit {} bits",
                if extended { 29 } else { 11 }
            )));
        }
        if payload.len() > 8 {
            return Err(RawCanError::InvalidFrame(format!(
                "{} data bytes (at most 8)",
                payload.len()
            )));
        }
        let mut data = [0u8; 8];
        data[..payload.len()].copy_from_slice(payload);
        Ok(CanFrame {
            id,
            extended,
            len: payload.len() as u8,
            data,
        })
    }

    /// The payload bytes.
    pub fn payload(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }

    fn to_libc(self) -> libc::can_frame {
        // SAFETY: can_frame is plain data; all-zero is a valid value (it has private padding).
        let mut frame: libc::can_frame = unsafe { std::mem::zeroed() };
        frame.can_id = self.id | if self.extended { EFF_FLAG } else { 0 };
        frame.can_dlc = self.len;
        frame.data = self.data;
        frame
    }

    fn from_libc(frame: &libc::can_frame) -> Self {
        let extended = frame.can_id & EFF_FLAG != 0;
        let len = frame.can_dlc.min(8);
        let mut data = [0u8; 8];
        data[..usize::from(len)].copy_from_slice(&frame.data[..usize::from(len)]);
        CanFrame {
            id: frame.can_id & if extended { EFF_MASK } else { SFF_MASK },
            extended,
            len,
            data,
        }
    }
}

/// candump's compact form: `123#DEADBEEF` (3 hex digits standard, 8 extended).
impl fmt::Display for CanFrame {
    fn fmt(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.extended {
            write!(formatter, "{:08X}#", self.id)?;
        } else {
            write!(formatter, "{:03X}#", self.id)?;
        }
        for byte in self.payload() {
            write!(formatter, "{byte:02X}")?;
        }
        Ok(())
    }
}

/// A CAN_RAW socket bound to one interface.
#[derive(Debug)]
pub struct RawCanSocket {
    fd: OwnedFd,
    iface: String,
}

impl RawCanSocket {
    /// Opens a CAN_RAW socket on `iface` (e.g. `vcan0`). Receives every frame on the bus,
    /// including those other sockets of this host send (the kernel's loopback default).
    pub fn open(iface: &str) -> Result<Self, RawCanError> {
        let name =
            CString::new(iface).map_err(|_| RawCanError::NoSuchInterface(iface.to_string()))?;
        // SAFETY: a valid NUL-terminated name.
        let ifindex = unsafe { libc::if_nametoindex(name.as_ptr()) };
        if ifindex == 0 {
            return Err(RawCanError::NoSuchInterface(iface.to_string()));
        }
        // SAFETY: plain syscall; the returned descriptor is owned below.
        let raw = unsafe {
            libc::socket(
                libc::PF_CAN,
                libc::SOCK_RAW | libc::SOCK_CLOEXEC,
                libc::CAN_RAW,
            )
        };
        if raw < 0 {
            return Err(os_error("socket(PF_CAN, SOCK_RAW, CAN_RAW)"));
        }
        // SAFETY: `raw` is a fresh descriptor nobody else owns.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        // SAFETY: sockaddr_can is plain data; zeroed then filled.
        let mut address: libc::sockaddr_can = unsafe { std::mem::zeroed() };
        address.can_family = libc::AF_CAN as libc::sa_family_t;
        address.can_ifindex = ifindex as libc::c_int;
        // SAFETY: a valid address of the size given.
        let bound = unsafe {
            libc::bind(
                fd.as_raw_fd(),
                (&address as *const libc::sockaddr_can).cast(),
                std::mem::size_of::<libc::sockaddr_can>() as libc::socklen_t,
            )
        };
        if bound != 0 {
            return Err(os_error("bind(CAN_RAW)"));
        }
        Ok(RawCanSocket {
            fd,
            iface: iface.to_string(),
        })
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// Receive only frames matching one of `(can_id, can_mask)` (kernel CAN_RAW_FILTER: a frame
    /// passes when `received_id & mask == can_id & mask`; ids include the EFF flag bit).
    pub fn set_filters(&self, filters: &[(u32, u32)]) -> Result<(), RawCanError> {
        let filters: Vec<libc::can_filter> = filters
            .iter()
            .map(|&(can_id, can_mask)| libc::can_filter { can_id, can_mask })
            .collect();
        // SAFETY: a valid array of can_filter of the byte length given.
        let set = unsafe {
            libc::setsockopt(
                self.fd.as_raw_fd(),
                libc::SOL_CAN_RAW,
                libc::CAN_RAW_FILTER,
                filters.as_ptr().cast(),
                std::mem::size_of_val(filters.as_slice()) as libc::socklen_t,
            )
        };
        if set != 0 {
            return Err(os_error("setsockopt(CAN_RAW_FILTER)"));
        }
        Ok(())
    }

    /// Sends one frame.
    pub fn send(&self, frame: &CanFrame) -> Result<(), RawCanError> {
        let raw = frame.to_libc();
        let size = std::mem::size_of::<libc::can_frame>();
        // SAFETY: writes `size` bytes from a valid can_frame.
        let written = unsafe {
            libc::write(
                self.fd.as_raw_fd(),
                (&raw as *const libc::can_frame).cast(),
                size,
            )
        };
        if written != size as isize {
            return Err(os_error("write(can_frame)"));
        }
        Ok(())
    }

    /// Receives one frame, waiting at most `timeout`; `Ok(None)` when none came in time.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<CanFrame>, RawCanError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let mut poll_fd = libc::pollfd {
                fd: self.fd.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            };
            let left_ms = left.as_millis().min(i32::MAX as u128) as libc::c_int;
            // SAFETY: one valid pollfd.
            let ready = unsafe { libc::poll(&mut poll_fd, 1, left_ms) };
            if ready < 0 {
                let error = std::io::Error::last_os_error();
                if error.kind() == std::io::ErrorKind::Interrupted {
                    continue;
                }
                return Err(RawCanError::Os {
                    operation: "poll",
                    source: error,
                });
            }
            if ready == 0 {
                if left.is_zero() {
                    return Ok(None);
                }
                continue;
            }
            // SAFETY: can_frame is plain data; read fills at most its size.
            let mut raw: libc::can_frame = unsafe { std::mem::zeroed() };
            let size = std::mem::size_of::<libc::can_frame>();
            // SAFETY: reads at most `size` bytes into a valid can_frame.
            let read = unsafe {
                libc::read(
                    self.fd.as_raw_fd(),
                    (&mut raw as *mut libc::can_frame).cast(),
                    size,
                )
            };
            if read < 0 {
                return Err(os_error("read(can_frame)"));
            }
            if read as usize != size {
                return Err(RawCanError::InvalidFrame(format!(
                    "read {read} bytes, a classic can_frame is {size}"
                )));
            }
            return Ok(Some(CanFrame::from_libc(&raw)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_print_like_candump() {
        let frame = CanFrame::standard(0x123, &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap();
        assert_eq!(frame.to_string(), "123#DEADBEEF");
        let frame = CanFrame::extended(0x1ABCDE, &[]).unwrap();
        assert_eq!(frame.to_string(), "001ABCDE#");
    }

    #[test]
    fn out_of_range_frames_are_rejected() {
        assert!(CanFrame::standard(0x800, &[]).is_err());
        assert!(CanFrame::extended(0x2000_0000, &[]).is_err());
        assert!(CanFrame::standard(0x1, &[0; 9]).is_err());
    }

    #[test]
    fn libc_conversion_round_trips() {
        for frame in [
            CanFrame::standard(0x7FF, &[1, 2, 3]).unwrap(),
            CanFrame::extended(0x1FFF_FFFF, &[9; 8]).unwrap(),
        ] {
            assert_eq!(CanFrame::from_libc(&frame.to_libc()), frame);
        }
    }

    #[test]
    fn a_missing_interface_is_named() {
        let error = RawCanSocket::open("nosuchcan7").unwrap_err();
        assert!(error.to_string().contains("nosuchcan7"), "{error}");
    }
}
