//! The live view: a Foxglove WebSocket server (the official `foxglove` SDK)
//! showing a running rig, as the `[live]` port.
//!
//! # Data path
//! The executive pushes every `every`-th tick (decimated to `rate_hz`) to
//! this port's output ring; the `actemu-live` thread pops whole ticks,
//! encodes them with the MCAP log's own encoder
//! ([`actemu_mcap::TickEncoder`]) and logs them on the SDK's raw channels,
//! one per log topic, with the log's `ros2msg` schema and `cdr` encoding.
//! Foxglove therefore decodes the live topics exactly as it decodes the
//! log: joint states, dynamic joint states, commands, load torque, timing,
//! events (flag edges and overruns). The lossless tick topic is left out
//! (it is for replay).
//!
//! # A slow viewer
//! The tick never waits on this port: a full ring drops the tick and
//! counts it (`ticks_dropped` in the port's report). The SDK never blocks
//! the `actemu-live` thread either: each client has a bounded message
//! queue (its `message_backlog_size`, 1024 messages by default) from which
//! the oldest message is dropped when full; a client whose control queue
//! fills is disconnected.
//!
//! # Rig file
//! ```toml
//! [live]
//! enabled = true              # default true when the section is present
//! address = "127.0.0.1:8765"  # loopback by default
//! rate_hz = 100               # ticks per second sent (the tick rate divided by a whole number)
//! ```
#![deny(missing_docs)]

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use actemu_core::{
    CheckReport, Counter, Health, OutputReceiver, Port, PortConfig, PortContext, PortOpenError,
    PortReport, PortSpec, RigInfo, SectionError, TickBuf,
};
use actemu_mcap::{EdgeEvents, TickEncoder, Topics};
use actemu_msgs::builtin_interfaces::Time;
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};

/// The default address: loopback, Foxglove's usual port.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";
/// The default rate of ticks sent, Hz (a browser keeps up).
pub const DEFAULT_RATE_HZ: f64 = 100.0;

/// `[live]` as written.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveConfig {
    /// Serve the live view (default true when the section is present).
    #[serde(default = "yes")]
    pub enabled: bool,
    /// `host:port` to listen on (default [`DEFAULT_ADDRESS`]); port 0 picks
    /// a free one (the banner says which).
    #[serde(default = "default_address")]
    pub address: String,
    /// Ticks per second sent (default [`DEFAULT_RATE_HZ`]).
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
}

fn yes() -> bool {
    true
}
fn default_address() -> String {
    DEFAULT_ADDRESS.into()
}
fn default_rate() -> f64 {
    DEFAULT_RATE_HZ
}

impl PortConfig for LiveConfig {
    const SECTION: &'static str = "live";

    fn resolve(self, rig: &RigInfo) -> Result<Option<Box<dyn PortSpec>>, SectionError> {
        let addr: SocketAddr = self.address.parse().map_err(|e| {
            SectionError::new(
                "address",
                format!(
                    "must be host:port with a numeric host, e.g. \"{DEFAULT_ADDRESS}\" (got {:?}: {e})",
                    self.address
                ),
            )
        })?;
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return Err(SectionError::new(
                "rate_hz",
                format!("must be > 0 (got {})", self.rate_hz),
            ));
        }
        let _ = rig;
        Ok(self
            .enabled
            .then(|| Box::new(LiveSpec::new(addr, self.rate_hz)) as Box<dyn PortSpec>))
    }
}

/// A validated live view, ready to open (also what `run --live ADDR` adds).
#[derive(Debug, Clone, PartialEq)]
pub struct LiveSpec {
    addr: SocketAddr,
    rate_hz: f64,
}

impl LiveSpec {
    /// A live view on `addr` sending `rate_hz` ticks per second.
    pub fn new(addr: SocketAddr, rate_hz: f64) -> LiveSpec {
        LiveSpec { addr, rate_hz }
    }

    /// The rate asked for, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// The address to listen on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Every how many ticks one is sent at the rig's `rig_rate_hz`: the
    /// nearest whole divisor, at least 1.
    pub fn every(&self, rig_rate_hz: f64) -> u32 {
        (rig_rate_hz / self.rate_hz)
            .round()
            .clamp(1.0, u32::MAX as f64) as u32
    }
}

impl PortSpec for LiveSpec {
    fn section(&self) -> &'static str {
        LiveConfig::SECTION
    }

    fn check(&self, rig: &RigInfo) -> CheckReport {
        let every = self.every(rig.rate_hz);
        let mut r = CheckReport {
            lines: vec![format!(
                "live: Foxglove WebSocket on ws://{}, every {every} tick(s) ({:.4} Hz)",
                self.addr,
                rig.rate_hz / every as f64
            )],
            ..Default::default()
        };
        if !self.addr.ip().is_loopback() {
            r.warnings.push(format!(
                "live view on {} is reachable from other machines, without authentication",
                self.addr.ip()
            ));
        }
        r
    }

    fn open(&self, ctx: &mut PortContext<'_>) -> Result<Box<dyn Port>, PortOpenError> {
        let rig = ctx.rig().clone();
        let every = self.every(rig.rate_hz);
        let out_hz = rig.rate_hz / every as f64;
        let rx = ctx.output_ring(actemu_core::default_ring_ticks(out_hz), every);
        let runtime = actemu_core::port_runtime(LiveConfig::SECTION, &rig)?;
        let fox = Context::new();
        let topics = Topics::new(&actemu_core::ros_namespace(&rig.name));
        let channels = topics
            .view_schemas()
            .map(|t| {
                fox.channel_builder(t.topic)
                    .message_encoding("cdr")
                    .schema(Schema::new(t.schema_name, "ros2msg", t.schema.as_bytes()))
                    .build_raw()
            })
            .into_iter()
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| format!("live port: creating its channels: {e}"))?;
        let server = fox
            .websocket_server()
            .name(format!("actemu {}", rig.name))
            .bind(self.addr.ip().to_string(), self.addr.port())
            .tokio_runtime(runtime.handle());
        let handle = runtime
            .block_on(server.start())
            .map_err(|e| format!("live port: cannot listen on {}: {e}", self.addr))?;
        let url = format!("ws://{}:{}", self.addr.ip(), handle.port());
        ctx.banner(format!(
            "live: Foxglove WebSocket on {url} (every {every} tick(s), {out_hz:.4} Hz)"
        ));
        let stats = Arc::new(Stats::default());
        let stop = Arc::new(AtomicBool::new(false));
        let sender = Sender {
            channels: channels
                .try_into()
                .map_err(|_| "live port: channel count")?,
            enc: TickEncoder::new(&rig.actuators),
            edges: EdgeEvents::new(rig.n_channels()),
            period_ns: (rig.dt_s * 1e9).round() as u64,
            buf: Vec::with_capacity(4096 + rig.n_channels() * 512),
            stats: stats.clone(),
            _context: fox,
        };
        // Half the period of the ticks sent, at most 5 ms: the ring of
        // 250 ms never gets near full while the thread is scheduled.
        let poll = Duration::from_secs_f64((0.5 / out_hz).min(0.005));
        let stop2 = stop.clone();
        let thread = std::thread::Builder::new()
            .name("actemu-live".into())
            .spawn(move || sender.run(rx, &stop2, poll))
            .map_err(|e| format!("live port: cannot start its thread: {e}"))?;
        Ok(Box::new(LivePort {
            url,
            stats,
            stop,
            thread: Some(thread),
            server: Some(handle),
            runtime: Some(runtime),
        }))
    }
}

#[derive(Debug, Default)]
struct Stats {
    ticks_sent: AtomicU64,
    ticks_dropped: AtomicU64,
    events: AtomicU64,
}

/// The `actemu-live` thread's state: pops ticks, logs their messages.
struct Sender {
    /// In [`Topics::view_schemas`] order: events, joint states, dynamic
    /// joint states, commands, load torque, timing.
    channels: [Arc<RawChannel>; 6],
    enc: TickEncoder,
    edges: EdgeEvents,
    period_ns: u64,
    buf: Vec<u8>,
    stats: Arc<Stats>,
    /// Kept while the channels are used: dropping the context closes them.
    _context: Arc<Context>,
}

impl Sender {
    fn run(mut self, mut rx: OutputReceiver, stop: &AtomicBool, poll: Duration) {
        let mut t = TickBuf::new(self.enc.names().len());
        loop {
            // Read the flag before draining: what was pushed before it is
            // sent below.
            let stopping = stop.load(Ordering::Acquire);
            while rx.pop_tick(&mut t) {
                self.send(&t, rx.dropped_ticks());
            }
            self.stats
                .ticks_dropped
                .store(rx.dropped_ticks(), Ordering::Relaxed);
            if stopping {
                break;
            }
            std::thread::sleep(poll);
        }
    }

    fn send(&mut self, t: &TickBuf, dropped: u64) {
        let [events, joints, dynamic, commands, load, timing] = &self.channels;
        // The tick's deadline on the wall clock, as in the log; a lockstep
        // tick (no deadline) gets k·dt.
        let stamp_ns = match t.timing().stamp_ns {
            0 => t.tick().wrapping_mul(self.period_ns),
            s => s,
        };
        let stamp = Time::from_nanos(stamp_ns as i64);
        let meta = PartialMetadata::with_log_time(stamp_ns);
        let (enc, buf, stats) = (&self.enc, &mut self.buf, &self.stats);
        let _ = self.edges.scan(t.timing(), t.status(), |e| {
            enc.event(
                buf,
                stamp,
                t.tick(),
                e.kind,
                e.channel,
                e.count,
                &e.detail,
                "",
            );
            events.log_with_meta(buf, meta);
            stats.events.fetch_add(1, Ordering::Relaxed);
            Ok::<(), ()>(())
        });
        if joints.has_sinks() {
            enc.joint_states(buf, stamp, t.status());
            joints.log_with_meta(buf, meta);
        }
        if dynamic.has_sinks() {
            enc.dynamic_joint_states(buf, stamp, t.status());
            dynamic.log_with_meta(buf, meta);
        }
        if commands.has_sinks() {
            enc.commands(buf, t.inputs());
            commands.log_with_meta(buf, meta);
        }
        if load.has_sinks() {
            enc.load_torque(buf, t.inputs());
            load.log_with_meta(buf, meta);
        }
        if timing.has_sinks() {
            enc.timing(buf, stamp, t.tick(), t.timing(), dropped);
            timing.log_with_meta(buf, meta);
        }
        stats.ticks_sent.fetch_add(1, Ordering::Relaxed);
    }
}

/// The running live view.
struct LivePort {
    url: String,
    stats: Arc<Stats>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    server: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
}

impl Port for LivePort {
    fn report(&self) -> PortReport {
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let s = &self.stats;
        let clients = self.server.as_ref().map_or(0, |h| h.client_count()) as u64;
        let (sent, dropped) = (get(&s.ticks_sent), get(&s.ticks_dropped));
        PortReport {
            port: LiveConfig::SECTION,
            health: if dropped > 0 {
                Health::Warn
            } else {
                Health::Ok
            },
            status: format!("live {clients} viewer(s) {sent} sent {dropped} dropped"),
            summary: format!(
                "live view on {}: {sent} ticks sent, {dropped} dropped (ring full), {} events",
                self.url,
                get(&s.events)
            ),
            counters: vec![
                Counter {
                    name: "clients",
                    value: clients,
                },
                Counter {
                    name: "ticks_sent",
                    value: sent,
                },
                Counter {
                    name: "ticks_dropped",
                    value: dropped,
                },
                Counter {
                    name: "events",
                    value: get(&s.events),
                },
            ],
        }
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let (Some(h), Some(rt)) = (self.server.take(), &self.runtime) {
            // A client that does not close within a second is cut.
            rt.block_on(async {
                let _ = tokio::time::timeout(Duration::from_secs(1), h.stop().wait()).await;
            });
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_secs(1));
        }
    }
}

impl Drop for LivePort {
    fn drop(&mut self) {
        self.shutdown();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig(rate_hz: f64) -> RigInfo {
        RigInfo {
            name: "unit".into(),
            actuators: vec!["a".into()],
            channels: Vec::new(),
            dt_s: 1.0 / rate_hz,
            rate_hz,
            lockstep: false,
            rt_priority: None,
        }
    }

    fn section(text: &str) -> LiveConfig {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn the_defaults_are_loopback_8765_at_100_hz() {
        let c = section("");
        assert_eq!(
            (c.enabled, c.address.as_str(), c.rate_hz),
            (true, DEFAULT_ADDRESS, 100.0)
        );
        assert!(c.resolve(&rig(1000.0)).unwrap().is_some());
        assert!(
            section("enabled = false")
                .resolve(&rig(1000.0))
                .unwrap()
                .is_none()
        );
    }

    #[test]
    fn a_bad_address_or_rate_names_its_key() {
        let e = section("address = \"localhost:8765\"")
            .resolve(&rig(1000.0))
            .unwrap_err();
        assert_eq!(e.key, "address");
        assert!(e.message.contains("numeric host"), "{e}");
        for r in ["0", "-1", "nan"] {
            let e = section(&format!("rate_hz = {r}"))
                .resolve(&rig(1000.0))
                .unwrap_err();
            assert_eq!(e.key, "rate_hz", "{r}");
        }
    }

    #[test]
    fn the_decimation_is_the_nearest_whole_divisor_and_at_least_one() {
        let s = |hz| LiveSpec::new(DEFAULT_ADDRESS.parse().unwrap(), hz);
        assert_eq!(s(100.0).every(1000.0), 10);
        assert_eq!(s(100.0).every(2000.0), 20);
        assert_eq!(s(30.0).every(1000.0), 33);
        assert_eq!(s(5000.0).every(1000.0), 1);
    }

    #[test]
    fn check_warns_of_a_non_loopback_address() {
        let s = LiveSpec::new("0.0.0.0:8765".parse().unwrap(), 100.0);
        assert_eq!(s.check(&rig(1000.0)).warnings.len(), 1);
        let s = LiveSpec::new(DEFAULT_ADDRESS.parse().unwrap(), 100.0);
        assert!(s.check(&rig(1000.0)).warnings.is_empty());
    }
}
