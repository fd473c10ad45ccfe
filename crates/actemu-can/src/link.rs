//! The frame-socket seam under both CAN ports: where their frames go and
//! come from. A link is a SocketCAN interface (vcan or real CAN), or, for
//! an interface named `unix:<path>`, one `AF_UNIX` `SOCK_SEQPACKET`
//! connection to a peer listening at `<path>` that carries the same
//! `can_frame` (16 bytes) and `canfd_frame` (72 bytes) records, one per
//! datagram: the same per-frame syscalls (`read`, `sendmmsg`) on a kernel
//! without CAN. Everything above this module (decoding, counting, the
//! tasks) is the same code for both.

use crate::port::CanOpenError;
use socketcan::{CanFilter, SocketOptions};
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, IntoRawFd, OwnedFd};
use tokio::io::unix::AsyncFd;

/// The interface prefix of the `SOCK_SEQPACKET` stand-in.
pub const UNIX_PREFIX: &str = "unix:";

/// Whether `interface` is a valid link name: a SocketCAN interface of 1–15
/// bytes, or `unix:<path>` with a path of 1–107 bytes (`sun_path`).
pub fn valid_interface(interface: &str) -> bool {
    match interface.strip_prefix(UNIX_PREFIX) {
        Some(path) => (1..=107).contains(&path.len()) && !path.contains('\0'),
        None => (1..=15).contains(&interface.len()),
    }
}

/// The receive side of a link, registered with the runtime.
#[derive(Debug)]
pub(crate) struct FrameRx {
    fd: AsyncFd<OwnedFd>,
}

/// One frame as the ports see it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Received<'a> {
    /// A data frame.
    Data {
        /// The identifier without flag bits.
        id: u32,
        /// A 29-bit identifier.
        extended: bool,
        /// A CAN FD frame.
        fd: bool,
        /// The payload.
        data: &'a [u8],
    },
    /// A remote or error frame, or a datagram of neither frame size.
    Other,
}

/// The frame in the first `n` bytes read into `buf`.
pub(crate) fn view(buf: &libc::canfd_frame, n: usize) -> Received<'_> {
    let fd = match n {
        libc::CAN_MTU => false,
        libc::CANFD_MTU => true,
        _ => return Received::Other,
    };
    if buf.can_id & (libc::CAN_RTR_FLAG | libc::CAN_ERR_FLAG) != 0 {
        return Received::Other;
    }
    let extended = buf.can_id & libc::CAN_EFF_FLAG != 0;
    let id = buf.can_id
        & if extended {
            libc::CAN_EFF_MASK
        } else {
            libc::CAN_SFF_MASK
        };
    let max = if fd { 64 } else { 8 };
    Received::Data {
        id,
        extended,
        fd,
        data: &buf.data[..(buf.len as usize).min(max)],
    }
}

impl FrameRx {
    /// Waits for the next datagram and reads it into `buf`; its length
    /// ([`view`] makes a frame of it). A peer that closed the stand-in's
    /// connection is an error (`UnexpectedEof`), as a downed interface is.
    pub(crate) async fn recv(&self, buf: &mut libc::canfd_frame) -> io::Result<usize> {
        loop {
            let mut guard = self.fd.readable().await?;
            let r = guard.try_io(|fd| {
                // SAFETY: reading at most size_of(canfd_frame) bytes into
                // a plain-data canfd_frame we own.
                let n = unsafe {
                    libc::read(
                        fd.as_raw_fd(),
                        (buf as *mut libc::canfd_frame).cast(),
                        std::mem::size_of::<libc::canfd_frame>(),
                    )
                };
                match n {
                    0 => Err(io::Error::new(
                        io::ErrorKind::UnexpectedEof,
                        "the peer closed the link",
                    )),
                    n if n < 0 => Err(io::Error::last_os_error()),
                    n => Ok(n as usize),
                }
            });
            match r {
                Ok(r) => return r,
                Err(_would_block) => continue,
            }
        }
    }
}

fn open_error(interface: &str, what: &'static str, e: &io::Error) -> CanOpenError {
    crate::port::open_error(interface, what, e)
}

/// Bytes of socket receive buffer the RX socket asks for: the default
/// (~200 KiB, a few hundred CAN frames) overflows under a full-rate flood
/// while the RX task waits for a CPU, and a frame the kernel drops there
/// shows up as a rolling-counter jump and a rejected command.
const RX_BUFFER_BYTES: libc::c_int = 8 << 20;

/// Best effort: `SO_RCVBUFFORCE` (root: past `rmem_max`), else `SO_RCVBUF`
/// (capped by `rmem_max`); a refusal leaves the default, which only matters
/// under floods.
fn enlarge_receive_buffer(fd: &impl AsRawFd) {
    let size = RX_BUFFER_BYTES;
    for opt in [libc::SO_RCVBUFFORCE, libc::SO_RCVBUF] {
        // SAFETY: setsockopt on our own open socket with a c_int option value.
        let r = unsafe {
            libc::setsockopt(
                fd.as_raw_fd(),
                libc::SOL_SOCKET,
                opt,
                (&size as *const libc::c_int).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        };
        if r == 0 {
            return;
        }
    }
}

fn set_nonblocking(fd: &impl AsRawFd) -> io::Result<()> {
    // SAFETY: fcntl on our own open descriptor.
    unsafe {
        let flags = libc::fcntl(fd.as_raw_fd(), libc::F_GETFL);
        if flags < 0 || libc::fcntl(fd.as_raw_fd(), libc::F_SETFL, flags | libc::O_NONBLOCK) < 0 {
            return Err(io::Error::last_os_error());
        }
    }
    Ok(())
}

/// A blocking connect to the stand-in's listener at `path`, then
/// non-blocking.
fn connect_seqpacket(path: &str) -> io::Result<OwnedFd> {
    // SAFETY: a new socket; on success we own the descriptor.
    let raw = unsafe { libc::socket(libc::AF_UNIX, libc::SOCK_SEQPACKET | libc::SOCK_CLOEXEC, 0) };
    if raw < 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: raw is a valid descriptor nobody else owns.
    let fd = unsafe { OwnedFd::from_raw_fd(raw) };
    // SAFETY: sockaddr_un is plain data; all-zero is valid.
    let mut addr: libc::sockaddr_un = unsafe { std::mem::zeroed() };
    addr.sun_family = libc::AF_UNIX as libc::sa_family_t;
    let bytes = path.as_bytes();
    if bytes.len() >= addr.sun_path.len() {
        return Err(io::Error::from_raw_os_error(libc::ENAMETOOLONG));
    }
    for (d, s) in addr.sun_path.iter_mut().zip(bytes) {
        *d = *s as libc::c_char;
    }
    // SAFETY: addr is a valid sockaddr_un of the given size.
    let r = unsafe {
        libc::connect(
            fd.as_raw_fd(),
            (&addr as *const libc::sockaddr_un).cast(),
            std::mem::size_of::<libc::sockaddr_un>() as libc::socklen_t,
        )
    };
    if r < 0 {
        return Err(io::Error::last_os_error());
    }
    enlarge_receive_buffer(&fd);
    set_nonblocking(&fd)?;
    Ok(fd)
}

/// A SocketCAN RX socket on `iface` (CAN FD frames on) passing `filters`.
fn can_rx(iface: &str, filters: &[CanFilter]) -> Result<OwnedFd, CanOpenError> {
    let sock = <socketcan::CanFdSocket as socketcan::Socket>::open(iface)
        .map_err(|e| open_error(iface, "open", &e))?;
    sock.set_filters(filters)
        .map_err(|e| open_error(iface, "set_filters", &e))?;
    enlarge_receive_buffer(&sock);
    socketcan::Socket::set_nonblocking(&sock, true)
        .map_err(|e| open_error(iface, "set_nonblocking", &e))?;
    // SAFETY: into_raw_fd hands over ownership of the open descriptor.
    Ok(unsafe { OwnedFd::from_raw_fd(sock.into_raw_fd()) })
}

/// A non-blocking send-only SocketCAN socket on `iface` (the kernel drops
/// everything it would receive).
fn can_tx(iface: &str) -> Result<OwnedFd, CanOpenError> {
    let sock = <socketcan::CanFdSocket as socketcan::Socket>::open(iface)
        .map_err(|e| open_error(iface, "open", &e))?;
    socketcan::Socket::set_nonblocking(&sock, true)
        .map_err(|e| open_error(iface, "set_nonblocking", &e))?;
    sock.set_filter_drop_all()
        .map_err(|e| open_error(iface, "set_filter_drop_all", &e))?;
    // SAFETY: into_raw_fd hands over ownership of the open descriptor.
    Ok(unsafe { OwnedFd::from_raw_fd(sock.into_raw_fd()) })
}

fn unix_error(interface: &str, e: &io::Error) -> CanOpenError {
    match e.raw_os_error() {
        Some(libc::ENOENT) | Some(libc::ECONNREFUSED) => CanOpenError::NoSuchInterface {
            interface: interface.into(),
        },
        errno => CanOpenError::Socket {
            interface: interface.into(),
            what: "connect",
            errno: errno.unwrap_or(0),
        },
    }
}

fn rx_of(interface: &str, fd: OwnedFd) -> Result<FrameRx, CanOpenError> {
    // SAFETY: the AsyncFd owns the OwnedFd, so the descriptor stays open
    // and the same for the AsyncFd's whole life.
    unsafe { AsyncFd::register(fd) }
        .map(|fd| FrameRx { fd })
        .map_err(|e| open_error(interface, "register with the runtime", &e.into_parts().1))
}

/// An opened link: the receive side and `n_tx` send descriptors.
#[derive(Debug)]
pub(crate) struct Link {
    /// Receive.
    pub rx: FrameRx,
    /// Send (one per sending task).
    pub tx: Vec<OwnedFd>,
}

/// Opens `interface` inside the runtime (call it under `handle.enter()`):
/// SocketCAN: an RX socket passing `filters` and `n_tx` send-only sockets;
/// `unix:<path>`: one connection to the listener at `<path>`, shared by
/// all (the stand-in has no kernel filter: the ports ignore foreign ids
/// themselves, as they do on CAN).
pub(crate) fn open(
    interface: &str,
    filters: &[CanFilter],
    n_tx: usize,
) -> Result<Link, CanOpenError> {
    if let Some(path) = interface.strip_prefix(UNIX_PREFIX) {
        let fd = connect_seqpacket(path).map_err(|e| unix_error(interface, &e))?;
        let dup = |fd: &OwnedFd| fd.try_clone().map_err(|e| open_error(interface, "dup", &e));
        let tx = (0..n_tx).map(|_| dup(&fd)).collect::<Result<Vec<_>, _>>()?;
        return Ok(Link {
            rx: rx_of(interface, fd)?,
            tx,
        });
    }
    let rx = rx_of(interface, can_rx(interface, filters)?)?;
    let tx = (0..n_tx)
        .map(|_| can_tx(interface))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Link { rx, tx })
}

/// Opens the receive side again (after the interface went away). The
/// stand-in reconnects: a new connection that the peer must accept.
pub(crate) fn reopen_rx(interface: &str, filters: &[CanFilter]) -> Result<FrameRx, CanOpenError> {
    match interface.strip_prefix(UNIX_PREFIX) {
        Some(path) => rx_of(
            interface,
            connect_seqpacket(path).map_err(|e| unix_error(interface, &e))?,
        ),
        None => rx_of(interface, can_rx(interface, filters)?),
    }
}

/// Frames per `sendmmsg` call of [`send_frames`].
const SEND_BATCH: usize = 64;

/// Sends the first frames of `frames` (`mtu`: `CAN_MTU` for classic frames
/// laid out in a `canfd_frame`, `CANFD_MTU` for FD) with one non-blocking
/// `sendmmsg` (one syscall per batch, not per frame: on the UML guest a
/// syscall costs ~45 µs), without allocating. `MSG_NOSIGNAL`: a closed
/// stand-in peer is an `EPIPE` error, not a signal. Returns how many went out
/// (at least one), or the error of the first.
pub(crate) fn send_frames(
    sock: &impl std::os::fd::AsRawFd,
    frames: &[libc::canfd_frame],
    mtu: usize,
) -> io::Result<usize> {
    let n = frames.len().min(SEND_BATCH);
    if n == 0 {
        return Ok(0);
    }
    // SAFETY: iovec and mmsghdr are plain data; all-zero is valid.
    let mut iov: [libc::iovec; SEND_BATCH] = unsafe { std::mem::zeroed() };
    let mut msgs: [libc::mmsghdr; SEND_BATCH] = unsafe { std::mem::zeroed() };
    for i in 0..n {
        iov[i].iov_base = &frames[i] as *const libc::canfd_frame as *mut libc::c_void;
        iov[i].iov_len = mtu;
        msgs[i].msg_hdr.msg_iov = &mut iov[i];
        msgs[i].msg_hdr.msg_iovlen = 1;
    }
    // SAFETY: msgs/iov point into `frames` and live across the call; the
    // socket is bound (sendto without an address).
    let r = unsafe {
        libc::sendmmsg(
            sock.as_raw_fd(),
            msgs.as_mut_ptr(),
            n as u32,
            libc::MSG_DONTWAIT | libc::MSG_NOSIGNAL,
        )
    };
    if r > 0 {
        Ok(r as usize)
    } else {
        Err(io::Error::last_os_error())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interface_names_are_can_names_or_unix_paths() {
        assert!(valid_interface("vcan0"));
        assert!(!valid_interface(""));
        assert!(!valid_interface("a_very_long_name0"));
        assert!(valid_interface("unix:/tmp/bus"));
        assert!(!valid_interface("unix:"));
        assert!(!valid_interface(&format!("unix:/{}", "x".repeat(107))));
    }

    #[test]
    fn views_of_classic_fd_remote_and_odd_datagrams() {
        // SAFETY: plain data.
        let mut f: libc::canfd_frame = unsafe { std::mem::zeroed() };
        f.can_id = 0x123;
        f.len = 3;
        f.data[..3].copy_from_slice(&[1, 2, 3]);
        assert_eq!(
            view(&f, libc::CAN_MTU),
            Received::Data {
                id: 0x123,
                extended: false,
                fd: false,
                data: &[1, 2, 3]
            }
        );
        f.can_id = 0x1003_F20A | libc::CAN_EFF_FLAG;
        f.len = 200;
        assert!(
            matches!(view(&f, libc::CANFD_MTU), Received::Data { id: 0x1003_F20A, extended: true, fd: true, data } if data.len() == 64)
        );
        f.can_id |= libc::CAN_RTR_FLAG;
        assert_eq!(view(&f, libc::CAN_MTU), Received::Other);
        f.can_id = 1;
        assert_eq!(view(&f, 20), Received::Other);
    }

    /// The stand-in carries a frame each way over a real connection.
    #[test]
    fn the_seqpacket_stand_in_carries_frames_both_ways() {
        let dir = std::env::temp_dir().join(format!("actemu-link-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bus");
        let _ = std::fs::remove_file(&path);
        let listener = listen(&path);
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let _g = rt.enter();
        let name = format!("unix:{}", path.display());
        let link = open(&name, &[], 1).unwrap();
        // SAFETY: accept on our listening socket.
        let peer = unsafe {
            OwnedFd::from_raw_fd(libc::accept(
                listener.as_raw_fd(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
            ))
        };
        // SAFETY: plain data.
        let mut f: libc::canfd_frame = unsafe { std::mem::zeroed() };
        f.can_id = 0x100;
        f.len = 2;
        f.data[0] = 7;
        // SAFETY: writing a whole can_frame from our buffer.
        let n = unsafe {
            libc::write(
                peer.as_raw_fd(),
                (&f as *const libc::canfd_frame).cast(),
                libc::CAN_MTU,
            )
        };
        assert_eq!(n as usize, libc::CAN_MTU);
        // SAFETY: plain data.
        let mut got: libc::canfd_frame = unsafe { std::mem::zeroed() };
        let n = rt.block_on(link.rx.recv(&mut got)).unwrap();
        assert_eq!(
            view(&got, n),
            Received::Data {
                id: 0x100,
                extended: false,
                fd: false,
                data: &[7, 0]
            }
        );
        f.can_id = 0x300;
        assert_eq!(send_frames(&link.tx[0], &[f, f], libc::CAN_MTU).unwrap(), 2);
        // SAFETY: reading into our buffer.
        let n = unsafe {
            libc::read(
                peer.as_raw_fd(),
                (&mut got as *mut libc::canfd_frame).cast(),
                72,
            )
        };
        assert_eq!((n as usize, got.can_id), (libc::CAN_MTU, 0x300));
        // The peer goes away (with our second frame unread: a reset).
        drop(peer);
        let e = rt.block_on(link.rx.recv(&mut got)).unwrap_err();
        assert!(
            matches!(
                e.kind(),
                io::ErrorKind::UnexpectedEof | io::ErrorKind::ConnectionReset
            ),
            "{e:?}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    pub(crate) fn listen(path: &std::path::Path) -> OwnedFd {
        // SAFETY: a new socket we own.
        let fd =
            unsafe { OwnedFd::from_raw_fd(libc::socket(libc::AF_UNIX, libc::SOCK_SEQPACKET, 0)) };
        // SAFETY: plain data.
        let mut addr: libc::sockaddr_un = unsafe { std::mem::zeroed() };
        addr.sun_family = libc::AF_UNIX as libc::sa_family_t;
        for (d, s) in addr
            .sun_path
            .iter_mut()
            .zip(path.as_os_str().as_encoded_bytes())
        {
            *d = *s as libc::c_char;
        }
        // SAFETY: valid address and socket.
        unsafe {
            assert_eq!(
                libc::bind(
                    fd.as_raw_fd(),
                    (&addr as *const libc::sockaddr_un).cast(),
                    std::mem::size_of::<libc::sockaddr_un>() as libc::socklen_t
                ),
                0
            );
            assert_eq!(libc::listen(fd.as_raw_fd(), 4), 0);
        }
        fd
    }
}
