//! Test and bench harness: a real-time rig (core `Executive`) behind the CAN
//! port, a recorder of every tick (sampled inputs and statuses, and the
//! tick's sample time), and a raw-socket client that runs as a second
//! process (this test binary re-executed with `ACTEMU_CAN_CLIENT` set).
#![allow(dead_code)]

use actemu_can::{CanConfig, CanPortHandle, CanStats};
use actemu_core::testing::servo_with_float;
use actemu_core::{
    ChannelConfig, ChannelInput, ChannelStatus, Executive, InputBus, InputFrame, OutputRecord,
    RigBuilder, RunReport, SchedConfig, TickHook, clock, output_ring,
};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

/// Natural frequency of channel `ch`'s servo (different per channel so
/// that a channel mix-up shows).
pub fn omega(ch: usize) -> f64 {
    40.0 + 10.0 * ch as f64
}

pub fn names(n: usize) -> Vec<String> {
    (0..n).map(|i| format!("act{i}")).collect()
}

pub fn rig(n: usize, dt_s: f64, cfg: &ChannelConfig) -> actemu_core::Rig {
    let mut b = RigBuilder::new(dt_s).seed(7);
    for ch in 0..n {
        b = b.channel(cfg.clone(), servo_with_float(dt_s, omega(ch)));
    }
    b.build().expect("rig")
}

/// Records each tick's sample time (CLOCK_MONOTONIC, taken right after the
/// core's input sample).
struct TimeHook(Arc<Mutex<Vec<u64>>>);

impl TickHook for TimeHook {
    fn sample(&mut self, _tick: u64, _inputs: &mut InputFrame) {
        self.0.lock().unwrap().push(clock::now_ns());
    }
}

pub struct Tick {
    pub tick: u64,
    pub inputs: Vec<ChannelInput>,
    pub status: Vec<ChannelStatus>,
}

/// The port under test.
pub enum PortUnderTest {
    /// The DBC protocol's port.
    Can(CanPortHandle),
    /// The DroneCAN node.
    DroneCan(actemu_can::dronecan::DroneCanHandle),
}

pub struct Running {
    pub port: Option<PortUnderTest>,
    pub rt: tokio::runtime::Runtime,
    stop: Arc<AtomicBool>,
    exec: Option<std::thread::JoinHandle<Result<RunReport, actemu_core::SchedError>>>,
    recorder: actemu_core::OutputReceiver,
    times: Arc<Mutex<Vec<u64>>>,
    pub n: usize,
    pub dt_s: f64,
    pub chan: ChannelConfig,
    pub started_ns: u64,
}

pub struct Finished {
    pub report: RunReport,
    /// The DBC port's counters (default for a DroneCAN run).
    pub stats: CanStats,
    /// The DroneCAN node's counters, for a DroneCAN run.
    pub dronecan_stats: Option<actemu_can::dronecan::DroneCanStats>,
    pub ticks: Vec<Tick>,
    pub times: Vec<u64>,
    pub wall_s: f64,
    pub cpu_s: f64,
}

/// Makes the calling thread SCHED_FIFO at `prio` (ignored if not allowed).
pub fn set_fifo(prio: i32) {
    let param = libc::sched_param {
        sched_priority: prio,
    };
    // SAFETY: param is valid; pthread_self() is the calling thread.
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
}

/// CPU time of this whole process (all threads), s.
pub fn process_cpu_s() -> f64 {
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: ru is a valid, writable rusage.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// Starts rig + port. `record_ticks` sizes the recorder ring (it is
/// drained at the end, so it must hold the whole run).
pub fn start(
    cfg: &CanConfig,
    n: usize,
    dt_s: f64,
    chan: ChannelConfig,
    record_ticks: usize,
    priority: Option<i32>,
) -> Running {
    let cfg = cfg.clone();
    start_port(
        n,
        dt_s,
        chan,
        record_ticks,
        priority,
        cfg.state_every_n_ticks,
        move |h, w, rx| {
            PortUnderTest::Can(actemu_can::spawn(h, &cfg, &names(n), dt_s, w, rx).expect("spawn"))
        },
    )
}

/// Starts rig + the DroneCAN node of `setup`.
pub fn start_dronecan(
    setup: &actemu_can::dronecan::NodeSetup,
    n: usize,
    dt_s: f64,
    chan: ChannelConfig,
    record_ticks: usize,
    priority: Option<i32>,
) -> Running {
    let setup = setup.clone();
    start_port(
        n,
        dt_s,
        chan,
        record_ticks,
        priority,
        setup.status_every_n_ticks,
        move |h, w, rx| {
            PortUnderTest::DroneCan(
                actemu_can::dronecan::spawn(h, &setup, n, dt_s, w, rx).expect("spawn"),
            )
        },
    )
}

/// Starts rig + the port `open` makes from the runtime, an input writer and
/// an output ring of every `every`-th tick.
pub fn start_port(
    n: usize,
    dt_s: f64,
    chan: ChannelConfig,
    record_ticks: usize,
    priority: Option<i32>,
    every: u32,
    open: impl FnOnce(
        &tokio::runtime::Handle,
        actemu_core::InputWriter,
        actemu_core::OutputReceiver,
    ) -> PortUnderTest,
) -> Running {
    // The port's threads run SCHED_FIFO just below the real-time loop when
    // the loop does (root, as in the VM): on the one-CPU UML guest, with
    // HZ=100 time slices, a normal-priority RX thread can otherwise be kept
    // off the CPU for a whole 10 ms slice between receiving and publishing.
    let port_prio = priority.map(|p| p - 10);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .on_thread_start(move || {
            if let Some(p) = port_prio {
                set_fifo(p);
            }
        })
        .build()
        .unwrap();
    let mut bus = InputBus::new(n);
    let writer = bus.writer();
    let (sink, rx) = output_ring(1024, n, every);
    let (rec_sink, recorder) = output_ring(record_ticks, n, 1);
    let port = open(rt.handle(), writer, rx);
    let times = Arc::new(Mutex::new(Vec::with_capacity(record_ticks)));
    let t2 = times.clone();
    let mut sched = SchedConfig::new((dt_s * 1e9).round() as u64);
    sched.priority = priority;
    let exec = Executive::new(rig(n, dt_s, &chan), sched)
        .inputs(bus.into_sampler())
        .output(sink)
        .output(rec_sink)
        .hook(move || Box::new(TimeHook(t2)));
    let stop = Arc::new(AtomicBool::new(false));
    let started_ns = clock::now_ns();
    let exec = exec.spawn(stop.clone()).expect("exec");
    Running {
        port: Some(port),
        rt,
        stop,
        exec: Some(exec),
        recorder,
        times,
        n,
        dt_s,
        chan,
        started_ns,
    }
}

impl Running {
    /// The DBC port's counters now.
    pub fn stats(&self) -> CanStats {
        match self.port.as_ref().unwrap() {
            PortUnderTest::Can(p) => p.stats(),
            PortUnderTest::DroneCan(_) => panic!("a DroneCAN run has no CanStats"),
        }
    }

    pub fn finish(mut self, cpu0: f64) -> Finished {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let report = self.exec.take().unwrap().join().unwrap().expect("run");
        let wall_s = (clock::now_ns() - self.started_ns) as f64 * 1e-9;
        let cpu_s = process_cpu_s() - cpu0;
        // Let the TX task drain the last ticks.
        std::thread::sleep(std::time::Duration::from_millis(50));
        let (stats, dronecan_stats) = match self.port.take().unwrap() {
            PortUnderTest::Can(p) => (p.shutdown(), None),
            PortUnderTest::DroneCan(p) => (CanStats::default(), Some(p.shutdown())),
        };
        let mut ticks: Vec<Tick> = Vec::new();
        while let Some(r) = self.recorder.pop() {
            match r {
                OutputRecord::Tick { tick, .. } => ticks.push(Tick {
                    tick,
                    inputs: Vec::with_capacity(self.n),
                    status: Vec::with_capacity(self.n),
                }),
                OutputRecord::Channel { input, status, .. } => {
                    let t = ticks.last_mut().unwrap();
                    t.inputs.push(input);
                    t.status.push(status);
                }
            }
        }
        if self.recorder.dropped_ticks() != 0 {
            panic!(
                "recorder ring too small: {} ticks dropped; run: {} ticks in {wall_s:.2} s, cpu {cpu_s:.2} s, {stats:?}",
                self.recorder.dropped_ticks(),
                report.ticks
            );
        }
        let times = self.times.lock().unwrap().clone();
        Finished {
            report,
            stats,
            dronecan_stats,
            ticks,
            times,
            wall_s,
            cpu_s,
        }
    }
}

impl Finished {
    /// Replays the sampled inputs through a LockstepRunner on an identical
    /// rig: every status must be bit-identical.
    pub fn assert_lockstep_equal(&self, n: usize, dt_s: f64, chan: &ChannelConfig) {
        let mut ls = Executive::new(rig(n, dt_s, chan), SchedConfig::new((dt_s * 1e9) as u64))
            .into_lockstep();
        for (k, t) in self.ticks.iter().enumerate() {
            assert_eq!(t.tick, k as u64, "recorded ticks are contiguous");
            let s = ls.step_with(&t.inputs);
            for ch in 0..n {
                let (a, b) = (&s[ch], &t.status[ch]);
                let bits = |s: &ChannelStatus| {
                    [
                        s.cmd_applied,
                        s.load_torque,
                        s.delta,
                        s.delta_dot,
                        s.delta_ddot,
                    ]
                    .map(f64::to_bits)
                };
                assert_eq!(bits(a), bits(b), "tick {k} channel {ch}: lockstep differs");
                assert_eq!(
                    (a.last_seq, a.flags),
                    (b.last_seq, b.flags),
                    "tick {k} ch {ch}"
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------
// The client process.

pub const CLIENT_ENV: &str = "ACTEMU_CAN_CLIENT";

/// The command value of batch `j` for channel `ch`, as a raw i16 (so the
/// test knows the wire value exactly).
pub fn cmd_raw(j: u64, ch: usize) -> i16 {
    let v = 0.2 * ((j as f64) * 2.0 * std::f64::consts::PI / 400.0 + ch as f64).sin();
    (v / 1e-4).round() as i16
}

pub fn load_raw(j: u64, ch: usize) -> i16 {
    ((j % 50) as i16 - 25) * 4 + ch as i16
}

/// Spawns this test binary as the client process; returns its stdout.
pub fn run_client(args: &str) -> std::process::Child {
    actemu_testkit::rerun_test("client_process")
        .env(CLIENT_ENV, args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .expect("client process")
}

#[derive(Debug, Default)]
pub struct ClientLog {
    /// (id, data) of every state frame, in arrival order.
    pub states: Vec<(u32, Vec<u8>)>,
    /// (ch, batch j, send time ns) of every command sent.
    pub commands: Vec<(usize, u64, u64)>,
    /// Latencies of commands (send → first state with its echo), ns.
    pub latencies_ns: Vec<u64>,
    pub loads: u64,
}

pub fn parse_client(out: &str) -> ClientLog {
    let mut log = ClientLog::default();
    for line in out.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("S") => {
                let id = u32::from_str_radix(it.next().unwrap(), 16).unwrap();
                let hex = it.next().unwrap_or("");
                log.states.push((id, actemu_testkit::hex_bytes(hex)));
            }
            Some("C") => {
                let v: Vec<u64> = it.map(|x| x.parse().unwrap()).collect();
                log.commands.push((v[0] as usize, v[1], v[2]));
            }
            Some("LAT") => log.latencies_ns.push(it.next().unwrap().parse().unwrap()),
            Some("L") => log.loads += 1,
            _ => {}
        }
    }
    log
}

pub fn kv<'a>(spec: &'a str, key: &str) -> Option<&'a str> {
    spec.split(';')
        .filter_map(|p| p.split_once('='))
        .find(|(k, _)| *k == key)
        .map(|(_, v)| v)
}

/// The client: paced by the state frames. After each complete set of
/// states (the frame of the last actuator, then draining whatever else is
/// queued), it sends one command per commanded actuator (counter j mod 16,
/// value `cmd_raw(j, ch)`) and every 10th batch a load torque. It prints
/// `S id hex` per state, `C ch j t_ns` per command, `LAT ns` per echo seen
/// (the time from sending a command to the first state frame echoing it).
pub fn client_main(spec: &str) {
    use socketcan::{
        CanAnyFrame, CanDataFrame, CanFdSocket, EmbeddedFrame, Frame, Socket, SocketOptions,
        StandardId,
    };
    use std::io::Write;
    let iface = kv(spec, "iface").unwrap_or("vcan0");
    let n: usize = kv(spec, "n").unwrap().parse().unwrap();
    let cmd_n: usize = kv(spec, "cmd_n").map_or(n, |v| v.parse().unwrap());
    let batches: u64 = kv(spec, "batches").unwrap().parse().unwrap();
    let quiet = kv(spec, "quiet").is_some();
    let seconds: Option<f64> = kv(spec, "seconds").map(|v| v.parse().unwrap());
    let t_start = actemu_core::clock::now_ns();
    let sock = CanFdSocket::open(iface).expect("client socket");
    sock.set_filters(&[socketcan::CanFilter::new(0x300, 0x700)])
        .unwrap();
    sock.set_read_timeout(std::time::Duration::from_millis(500))
        .unwrap();
    // A full-rate flood overflows the default buffer while the client waits
    // for the one CPU of the guest.
    actemu_testkit::set_receive_buffer(std::os::fd::AsRawFd::as_raw_fd(&sock), 8 << 20);
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    // libtest has printed "test client_process ... " without a newline.
    writeln!(out).unwrap();
    let mut pending: Vec<Option<(u8, u64)>> = vec![None; cmd_n];
    // Returns the actuator of a state frame.
    let on_state = |f: &CanAnyFrame,
                    out: &mut dyn Write,
                    pending: &mut Vec<Option<(u8, u64)>>|
     -> Option<usize> {
        let now = actemu_core::clock::now_ns();
        let (id, data) = match f {
            CanAnyFrame::Normal(f) => (f.raw_id(), f.data()),
            CanAnyFrame::Fd(f) => (f.raw_id(), f.data()),
            _ => return None,
        };
        // Only the rig's state frames: a flood on other ids (cangen) can reach
        // this socket before its filter is in place.
        let ch = id.checked_sub(0x300).map(|c| c as usize)?;
        if !quiet {
            let hex: String = data.iter().map(|b| format!("{b:02X}")).collect();
            writeln!(out, "S {id:X} {hex}").unwrap();
        }
        if let Some(Some((c, t))) = pending.get(ch).copied()
            && data.len() >= 8
            && data[7] == c
        {
            writeln!(out, "LAT {}", now - t).unwrap();
            pending[ch] = None;
        }
        Some(ch)
    };
    let mut j = 0u64;
    let mut tail_until: Option<u64> = None;
    loop {
        let f = match sock.read_frame() {
            Ok(f) => f,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if tail_until.is_some() {
                    break;
                }
                panic!("client: no state frame for 500 ms");
            }
            Err(e) => panic!("client read: {e}"),
        };
        let Some(ch) = on_state(&f, &mut out, &mut pending) else {
            continue;
        };
        if let Some(until) = tail_until {
            if actemu_core::clock::now_ns() > until {
                break;
            }
            continue;
        }
        if ch != n - 1 {
            continue;
        }
        // Drain what is already queued, so a burst of ticks is answered once.
        sock.set_nonblocking(true).unwrap();
        // (Bounded: a client slower than the bus would drain forever.)
        for _ in 0..4 * n {
            let Ok(f) = sock.read_frame() else { break };
            on_state(&f, &mut out, &mut pending);
        }
        sock.set_nonblocking(false).unwrap();
        for (ch, p) in pending.iter_mut().enumerate() {
            let raw = cmd_raw(j, ch).to_le_bytes();
            let c = (j % 16) as u8;
            let id = StandardId::new(0x100 + ch as u16).unwrap();
            let f = CanDataFrame::new(id, &[raw[0], raw[1], c]).unwrap();
            let t = actemu_core::clock::now_ns();
            sock.write_frame(&f).expect("send command");
            *p = Some((c, t));
            writeln!(out, "C {ch} {j} {t}").unwrap();
            if j.is_multiple_of(10) {
                let l = load_raw(j / 10, ch).to_le_bytes();
                let id = StandardId::new(0x200 + ch as u16).unwrap();
                let f = CanDataFrame::new(id, &[l[0], l[1], ((j / 10) % 16) as u8]).unwrap();
                sock.write_frame(&f).expect("send load");
                writeln!(out, "L").unwrap();
            }
        }
        j += 1;
        let timed_out =
            seconds.is_some_and(|s| (actemu_core::clock::now_ns() - t_start) as f64 * 1e-9 > s);
        if j == batches || timed_out {
            tail_until = Some(actemu_core::clock::now_ns() + 30_000_000);
        }
    }
    out.flush().unwrap();
}

/// The frame link's `SOCK_SEQPACKET` stand-in from the peer's side: a
/// listener the port connects to (`interface = "unix:<path>"`), and raw
/// frame reads and writes.
pub mod standin {
    use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

    pub fn zero() -> libc::canfd_frame {
        // SAFETY: plain data.
        unsafe { std::mem::zeroed() }
    }

    fn addr(path: &std::path::Path) -> libc::sockaddr_un {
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
        addr
    }

    fn socket() -> OwnedFd {
        // SAFETY: a new socket we own (no CLOEXEC: a child peer inherits it).
        unsafe { OwnedFd::from_raw_fd(libc::socket(libc::AF_UNIX, libc::SOCK_SEQPACKET, 0)) }
    }

    /// A listening socket at `path`, inherited by child processes.
    pub fn listen(path: &std::path::Path) -> OwnedFd {
        let _ = std::fs::remove_file(path);
        let fd = socket();
        let a = addr(path);
        // SAFETY: a valid address and socket.
        unsafe {
            let len = std::mem::size_of::<libc::sockaddr_un>() as libc::socklen_t;
            assert_eq!(
                libc::bind(fd.as_raw_fd(), (&a as *const libc::sockaddr_un).cast(), len),
                0
            );
            assert_eq!(libc::listen(fd.as_raw_fd(), 4), 0);
        }
        fd
    }

    /// A blocking connection to the listener at `path`.
    pub fn link_connect(path: &std::path::Path) -> OwnedFd {
        let fd = socket();
        let a = addr(path);
        // SAFETY: a valid address and socket.
        let r = unsafe {
            libc::connect(
                fd.as_raw_fd(),
                (&a as *const libc::sockaddr_un).cast(),
                std::mem::size_of::<libc::sockaddr_un>() as libc::socklen_t,
            )
        };
        assert_eq!(r, 0, "connect: {}", std::io::Error::last_os_error());
        fd
    }

    pub fn accept(listener: RawFd) -> OwnedFd {
        // SAFETY: accept on a listening socket; we own the result.
        let fd = unsafe { libc::accept(listener, std::ptr::null_mut(), std::ptr::null_mut()) };
        assert!(fd >= 0, "accept: {}", std::io::Error::last_os_error());
        // SAFETY: a new descriptor.
        unsafe { OwnedFd::from_raw_fd(fd) }
    }

    pub fn write_frame(fd: &OwnedFd, f: &libc::canfd_frame, mtu: usize) -> bool {
        // SAFETY: writing `mtu` bytes of a frame we own.
        unsafe {
            libc::write(fd.as_raw_fd(), (f as *const libc::canfd_frame).cast(), mtu) == mtu as isize
        }
    }

    /// One datagram into `f`: its length, 0 at EOF, < 0 on an error.
    pub fn read_frame(fd: &OwnedFd, f: &mut libc::canfd_frame, flags: libc::c_int) -> isize {
        // SAFETY: reading into a frame we own.
        unsafe {
            libc::recv(
                fd.as_raw_fd(),
                (f as *mut libc::canfd_frame).cast(),
                72,
                flags,
            )
        }
    }
}
