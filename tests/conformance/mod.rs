//! The Port conformance suite: one set of checks, written once against the
//! [`Peer`] trait, run against every transport with a real peer (this test
//! process) and a real emulator (an `actemu run` process), instantiated per
//! port by [`instantiate_conformance_tests!`] (iceoryx2's pattern).
//!
//! What every port must do (README.md, "Adding a transport"):
//! 1. the δ stream a peer receives equals `actemu sim` for the inputs the
//!    port applied, bit for bit (after the port's wire scaling);
//! 2. the state echoes the sequence number of the command applied, every
//!    command once and in order;
//! 3. each reject class is counted (in the run's summary) and not applied;
//! 4. two ports commanding the same channel merge by freshest arrival;
//! 5. a peer that disconnects and reconnects is served again while the run
//!    goes on;
//! 6. SIGTERM ends the run with exit 0 and a summary of the port's counters;
//! 7. a full output ring is counted and never blocks the tick. No peer
//!    process can hold a port's ring full on demand (the port's own thread
//!    drains it), so this check opens the port in-process through
//!    `PortSpec::open` and steps the rig in lockstep, far faster than the
//!    port drains, until the drop counter moves. The iceoryx2 port has no
//!    ring (it publishes inside the tick, and a subscriber's full queue
//!    loses its oldest state, which iceoryx2 does not count): its variant
//!    is in `shm.rs`.
//!
//! Every check waits for the event it needs with a generous deadline and
//! never counts messages in a wall-clock window, so the suite holds on a
//! loaded 2-core machine and in the one-CPU vcan micro-VM.

use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Child;
use std::sync::mpsc;
use std::sync::{Arc, atomic::AtomicBool};
use std::time::{Duration, Instant};

use actemu_core::{Executive, InputBus, PortContext};
use actemu_shm::ShmClient;

use actemu_testkit::Profile;

use crate::util::{sim_rows, spawn_run, stop_run, temp_dir, write};

#[cfg(feature = "can")]
mod can;
#[cfg(feature = "ros2")]
pub(crate) mod ros2;
mod shm;

/// How long a check waits for any one event.
pub const DEADLINE: Duration = Duration::from_secs(60);

/// A rig file written for one test.
#[derive(Debug, Clone)]
pub struct RigFile {
    /// The test's directory (models linked in).
    pub dir: PathBuf,
    /// The rig file.
    pub path: PathBuf,
    /// `[rig] name`, unique per test and process.
    pub name: String,
    /// The actuators, in channel order.
    pub actuators: Vec<String>,
    /// The tick period, s.
    pub dt_s: f64,
}

impl RigFile {
    /// A shipped rig renamed for `test`, with `sections` appended.
    pub fn shipped(
        port: &str,
        test: &str,
        file: &str,
        actuators: &[&str],
        sections: &str,
    ) -> RigFile {
        let dir = temp_dir(&format!("conf-{port}-{test}"));
        let name = format!("t-conf-{port}-{test}-{}", std::process::id());
        let text = format!(
            "{}\n{sections}\n",
            crate::util::shipped_with_name(file, &name)
        );
        let path = write(&dir, "rig.toml", &text);
        RigFile {
            dir,
            path,
            name,
            actuators: actuators.iter().map(|s| s.to_string()).collect(),
            dt_s: 1e-3,
        }
    }

    /// Number of channels.
    pub fn n(&self) -> usize {
        self.actuators.len()
    }
}

/// A running `actemu run` and its stderr.
pub struct Run {
    child: Option<Child>,
    lines: mpsc::Receiver<String>,
    /// The stderr lines read so far.
    pub seen: String,
}

impl Run {
    /// Starts `actemu run <rig> <args>`.
    pub fn start(rig: &RigFile, args: &[&str]) -> Run {
        let (child, lines) = spawn_run(&rig.dir, &rig.path, args);
        Run {
            child: Some(child),
            lines,
            seen: String::new(),
        }
    }

    /// Waits for a stderr line for which `f` is true and returns it.
    pub fn wait_line(&mut self, what: &str, f: impl Fn(&str) -> bool) -> String {
        let t0 = Instant::now();
        while t0.elapsed() < DEADLINE {
            match self.lines.recv_timeout(Duration::from_millis(200)) {
                Ok(l) => {
                    self.seen.push_str(&l);
                    self.seen.push('\n');
                    if f(&l) {
                        return l;
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
        }
        panic!("no stderr line {what}:\n{}", self.seen);
    }

    /// SIGTERM; the run must exit 0. Returns its whole stderr.
    pub fn stop(mut self) -> String {
        let rest = stop_run(self.child.take().unwrap(), &self.lines);
        format!("{}{rest}", self.seen)
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        // A failed check must not leave the emulator running.
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// What a send put into the rig, as the core sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Sent {
    /// Per channel, the sequence number the core stages (and the state
    /// echoes).
    pub seq: Vec<u64>,
    /// Per channel, the value the port stages (after its wire scaling).
    pub applied: Vec<f64>,
}

/// One channel of a state as a peer received it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservedChannel {
    /// δ, δ̇, δ̈ as on the wire (decoded).
    pub values: [f64; 3],
    /// The status flags as on the wire.
    pub flags: u32,
    /// The sequence echo as on the wire.
    pub echo: u64,
    /// The sampled load torque, if the port's state carries it.
    pub load: Option<f64>,
    /// The command the plant was driven with (after the command path), if
    /// the port's state carries it.
    pub command: Option<f64>,
}

/// One tick's state as a peer received it.
#[derive(Debug, Clone, PartialEq)]
pub struct Observed {
    /// The tick: absolute where the state carries it (or lets it be
    /// derived from the run's start); at least strictly increasing.
    pub tick: u64,
    /// Every channel, in order.
    pub channels: Vec<ObservedChannel>,
}

/// A malformed message a port must refuse, and the counter that counts it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RejectCase {
    /// What is wrong with it.
    pub what: &'static str,
    /// The `PortReport` counter it lands in.
    pub counter: &'static str,
}

/// A transport's peer: what the suite needs of a real client of a port.
pub trait Peer: Sized {
    /// The port's rig-file section.
    const PORT: &'static str;
    /// The counter of accepted commands, and whether it counts one per
    /// channel per send (a frame per actuator) instead of one per send.
    const COMMANDS: (&'static str, bool);
    /// The counter of ticks dropped by a full output ring (`None`: the
    /// port has no ring).
    const RING_DROPS: Option<&'static str>;
    /// The malformed messages of every reject class of the port.
    const REJECTS: &'static [RejectCase];
    /// What the port puts in the once-a-second status line (`None`: it
    /// adds nothing there).
    const STATUS: Option<&'static str>;

    /// Runs `body` (the test's body) where this port can live: here, in a
    /// private network namespace, in the vcan micro-VM. `test` is the
    /// test's full libtest name. May skip loudly.
    fn harness(test: &str, body: fn());
    /// The rig of `test` with this port enabled (and the iceoryx2 port
    /// too if `with_shm`, else off unless this is the iceoryx2 port).
    fn rig(test: &str, with_shm: bool) -> RigFile;
    /// A peer for `rig`, made before the run starts.
    fn open(rig: &RigFile) -> Self;
    /// Connects to the running port (waits until it serves this peer).
    fn connect(&mut self, run: &mut Run);
    /// Sends one command (a value per channel).
    fn send_command(&mut self, values: &[f64]) -> Sent;
    /// Sends one load torque (a value per channel); returns the values the
    /// port stages.
    fn send_load(&mut self, values: &[f64]) -> Vec<f64>;
    /// Sends the malformed message `case` (one of [`Peer::REJECTS`]).
    fn send_malformed(&mut self, case: &RejectCase);
    /// The next state, or `None` when none came by `deadline`.
    fn recv(&mut self, deadline: Instant) -> Option<Observed>;
    /// Disconnects and connects again as a new client.
    fn restart(&mut self, run: &mut Run);
    /// The wire echo of a core sequence number.
    fn echo_of(seq: u64) -> u64 {
        seq
    }
    /// What the peer receives for `actemu sim`'s δ, δ̇, δ̈ and flags.
    fn on_wire(values: [f64; 3], flags: u32) -> ([f64; 3], u32) {
        (values, flags)
    }
    /// The value of `counter` in the run's stderr (the port's summary).
    fn counter(stderr: &str, counter: &str) -> u64;
}

/// The number that ends `text` just before `key`, or starts right after it
/// (`number_near("… 3 refused", " refused", true)` is 3).
pub fn number_near(text: &str, key: &str, before: bool) -> u64 {
    let at = text
        .find(key)
        .unwrap_or_else(|| panic!("{key:?} not in {text}"));
    let s = if before {
        text[..at]
            .trim_end()
            .rsplit([' ', '('])
            .next()
            .unwrap()
            .to_string()
    } else {
        text[at + key.len()..]
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .to_string()
    };
    s.parse()
        .unwrap_or_else(|_| panic!("no number at {key:?} in {text}"))
}

/// The line of `stderr` that starts (after indentation) with `prefix` and
/// contains `marker` (the port's summary, not its banner).
pub fn summary_line<'a>(stderr: &'a str, prefix: &str, marker: &str) -> &'a str {
    stderr
        .lines()
        .map(str::trim_start)
        .find(|l| l.starts_with(prefix) && l.contains(marker))
        .unwrap_or_else(|| panic!("no summary line {prefix:?} in\n{stderr}"))
}

/// States received until one satisfies `f` (by [`DEADLINE`]), every one
/// appended to `states`.
pub fn recv_until<P: Peer>(
    peer: &mut P,
    states: &mut Vec<Observed>,
    what: &str,
    f: impl Fn(&Observed) -> bool,
) {
    let deadline = Instant::now() + DEADLINE;
    loop {
        let Some(s) = peer.recv(deadline) else {
            panic!(
                "{}: no state {what} by the deadline (last: {:?})",
                P::PORT,
                states.last()
            );
        };
        if let Some(p) = states.last() {
            assert!(s.tick > p.tick, "{}: ticks go backwards", P::PORT);
        }
        let done = f(&s);
        states.push(s);
        if done {
            return;
        }
    }
}

/// Waits until the state echoes `sent` on every channel.
pub fn wait_echo<P: Peer>(peer: &mut P, states: &mut Vec<Observed>, sent: &Sent) {
    recv_until(peer, states, &format!("echoing {:?}", sent.seq), |s| {
        s.channels
            .iter()
            .zip(&sent.seq)
            .all(|(c, &q)| c.echo == P::echo_of(q))
    });
}

/// Receives states until `n` more ticks have passed.
pub fn wait_ticks<P: Peer>(peer: &mut P, states: &mut Vec<Observed>, n: u64) {
    let from = states.last().map_or(0, |s| s.tick);
    recv_until(peer, states, &format!("{n} ticks after {from}"), |s| {
        s.tick >= from + n
    });
}

/// An input whose tick is known to lie in `(lo, hi]`; `at` is the tick
/// assumed (moved earlier by the first mismatch with `sim`).
struct Applied {
    ch: usize,
    cmd: bool,
    value: f64,
    lo: u64,
    hi: u64,
    at: u64,
}

/// (1) and (2): a script of commands and load torques paced by the states
/// the peer receives (each command waits for its echo, then 20 ticks; one
/// silence of 150 ticks lets the command timeout act), then the applied
/// inputs rebuilt from the stream as an `actemu sim` profile.
pub fn the_state_stream_equals_sim_and_echoes_every_command_in_order<P: Peer>() {
    // A state lost right where an input applied leaves its tick uncertain
    // within the gap; the comparison places it, one sim run per tick of
    // doubt. A long loss (a DDS reader descheduled for seconds on a loaded
    // machine) would take too many: then the scenario runs again on a
    // fresh run, at most 3 times (the loss itself is not what this checks).
    for attempt in 1.. {
        match stream_attempt::<P>(attempt) {
            Ok(()) => return,
            Err(why) if attempt < 3 => eprintln!("{}: attempt {attempt}: {why}; again", P::PORT),
            Err(why) => panic!("{}: {why}", P::PORT),
        }
    }
}

/// One profile row's cells, a value per channel or `None` (held).
type Cells = Vec<Option<f64>>;

/// Widest doubt about an input's tick the comparison resolves.
const MAX_UNCERTAIN_TICKS: u64 = 100;

/// One run of the stream check; `Err` when lost states leave an input's
/// tick too uncertain to place.
fn stream_attempt<P: Peer>(attempt: u32) -> Result<(), String> {
    let rig = P::rig(&format!("stream-{attempt}"), false);
    let n = rig.n();
    let mut peer = P::open(&rig);
    let mut run = Run::start(&rig, &[]);
    peer.connect(&mut run);
    let mut states: Vec<Observed> = Vec::new();
    recv_until(&mut peer, &mut states, "at all", |_| true);
    // (tick last seen when sent, what was sent)
    let mut cmds: Vec<(u64, Sent)> = Vec::new();
    let mut loads: Vec<(u64, Vec<f64>, usize)> = Vec::new();
    let bursts = 16;
    for j in 0..bursts {
        let seen = states.last().unwrap().tick;
        if j % 3 == 0 {
            let k = loads.len() as f64;
            let tl: Vec<f64> = (0..n)
                .map(|c| 25.0 * (k + 1.0) * if c % 2 == 0 { 1.0 } else { -1.0 } + c as f64)
                .collect();
            let applied = peer.send_load(&tl);
            if states[0].channels[0].load.is_some() {
                // Where the state shows it, wait for the load: a port may
                // number messages of two topics in arrival order, which
                // DDS keeps only within a topic.
                recv_until(&mut peer, &mut states, "showing the load", |s| {
                    s.channels
                        .iter()
                        .zip(&applied)
                        .all(|(c, v)| c.load.is_some_and(|l| l.to_bits() == v.to_bits()))
                });
            }
            loads.push((seen, applied, j));
        }
        let seen = states.last().unwrap().tick;
        let x = 0.02 * (j % 7) as f64 - 0.05;
        let v: Vec<f64> = (0..n)
            .map(|c| if c % 2 == 0 { x } else { -0.7 * x + 0.01 })
            .collect();
        let sent = peer.send_command(&v);
        cmds.push((seen, sent.clone()));
        wait_echo(&mut peer, &mut states, &sent);
        wait_ticks(
            &mut peer,
            &mut states,
            if j == bursts / 2 { 150 } else { 20 },
        );
    }
    let stderr = run.stop();

    // (2) The echo: on every channel, each change names the next command
    // sent, at a tick after the last state the peer had when sending it.
    let mut applied: Vec<Applied> = Vec::new();
    let mut cmd_tick = vec![vec![0u64; cmds.len()]; n];
    for (c, ticks) in cmd_tick.iter_mut().enumerate() {
        assert_eq!(
            states[0].channels[c].echo,
            P::echo_of(0),
            "{}: the first state already echoes a command",
            P::PORT
        );
        let mut next = 0;
        for w in states.windows(2) {
            let (prev, s) = (&w[0], &w[1]);
            if s.channels[c].echo == prev.channels[c].echo {
                continue;
            }
            assert!(next < cmds.len(), "ch {c}: an echo after the last command");
            let (seen, sent) = &cmds[next];
            assert_eq!(
                s.channels[c].echo,
                P::echo_of(sent.seq[c]),
                "{}: ch {c} tick {}: command {next} applied in order, none skipped\n{stderr}",
                P::PORT,
                s.tick
            );
            assert!(
                s.tick > *seen,
                "ch {c}: command {next} applied at {} but sent after tick {seen}",
                s.tick
            );
            ticks[next] = s.tick;
            applied.push(Applied {
                ch: c,
                cmd: true,
                value: sent.applied[c],
                lo: prev.tick.max(*seen),
                hi: s.tick,
                at: s.tick,
            });
            next += 1;
        }
        assert_eq!(next, cmds.len(), "ch {c}: every command applied\n{stderr}");
    }
    // Load torques: where the state shows them, at the tick they first
    // appear; otherwise somewhere after the tick the peer had seen and at
    // or before the tick of the command sent right after them.
    for (seen, values, burst) in &loads {
        for (c, &value) in values.iter().enumerate() {
            let hi = cmd_tick[c][*burst];
            let shown = states.windows(2).find(|w| {
                w[1].channels[c]
                    .load
                    .is_some_and(|l| l.to_bits() == value.to_bits())
                    && w[0].channels[c]
                        .load
                        .is_some_and(|l| l.to_bits() != value.to_bits())
            });
            let (lo, hi) = match shown {
                Some(w) => (w[0].tick.max(*seen), w[1].tick),
                None => {
                    assert!(
                        states[0].channels[c].load.is_none(),
                        "ch {c}: load {value} never shown"
                    );
                    (*seen, hi)
                }
            };
            applied.push(Applied {
                ch: c,
                cmd: false,
                value,
                lo,
                hi,
                at: hi,
            });
        }
    }

    if let Some(a) = applied.iter().find(|a| a.hi - a.lo > MAX_UNCERTAIN_TICKS) {
        return Err(format!(
            "the tick of an input on channel {} is uncertain over {} ticks (states lost)",
            a.ch,
            a.hi - a.lo
        ));
    }
    // (1) `actemu sim` on the applied inputs: every received state equal,
    // bit for bit. An input whose tick is uncertain (a load the state does
    // not show, a state lost right where an input applied) starts at the
    // latest tick it can have and moves to where the first mismatch says.
    let last = states.last().unwrap().tick;
    let mut sims = 0;
    loop {
        sims += 1;
        // Per tick: the command and the load-torque cells (None: held).
        let mut rows: HashMap<u64, (Cells, Cells)> = HashMap::new();
        for a in &applied {
            let r = rows
                .entry(a.at)
                .or_insert_with(|| (vec![None; n], vec![None; n]));
            if a.cmd {
                r.0[a.ch] = Some(a.value);
            } else {
                r.1[a.ch] = Some(a.value);
            }
        }
        let mut ticks: Vec<u64> = rows.keys().copied().collect();
        ticks.sort();
        let mut profile = Profile::new(&rig.actuators);
        for k in ticks {
            let (cmd, tl) = &rows[&k];
            profile.row(k as f64 * rig.dt_s, cmd, tl);
        }
        let sim = sim_rows(&rig.dir, &rig.path, &profile, last + 1, rig.dt_s);
        let mut mismatch: Option<(u64, usize, String)> = None;
        'states: for s in &states {
            let row = &sim[s.tick as usize];
            for (c, ch) in s.channels.iter().enumerate() {
                let cell = |j: usize| row[2 + 4 * c + j].parse::<f64>().unwrap();
                let flags: u32 = row[2 + 4 * c + 3].parse().unwrap();
                let (want, want_flags) = P::on_wire([cell(0), cell(1), cell(2)], flags);
                let same = want
                    .iter()
                    .zip(&ch.values)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                if !same || want_flags != ch.flags {
                    mismatch = Some((
                        s.tick,
                        c,
                        format!(
                            "tick {} ch {c}: received {:?} flags {}, sim gives {want:?} flags {want_flags}",
                            s.tick, ch.values, ch.flags
                        ),
                    ));
                    break 'states;
                }
            }
        }
        let Some((km, c, what)) = mismatch else {
            break;
        };
        // The latest input of this channel that can be earlier: not after
        // the mismatch, and, if assumed there already, one tick earlier (a
        // small input may show only once the wire's rounding flips).
        let fix = applied
            .iter_mut()
            .filter(|a| a.ch == c && a.lo < km && a.at > a.lo + 1)
            .max_by_key(|a| a.at);
        match fix {
            Some(a) if a.at > km => a.at = km,
            Some(a) => a.at -= 1,
            None => panic!(
                "{}: {what} (no input of uncertain tick explains it; after {sims} sims)\ninputs (channel, command?, value, after tick, by tick, assumed at): {:?}\n{stderr}",
                P::PORT,
                applied
                    .iter()
                    .map(|a| (a.ch, a.cmd, a.value, a.lo, a.hi, a.at))
                    .collect::<Vec<_>>()
            ),
        }
        assert!(sims < 400, "{}: {what}: no convergence\n{stderr}", P::PORT);
    }
    // The silence let the command timeout act, and the wire said so.
    let (_, stale) = P::on_wire([0.0; 3], actemu_core::Flags::STALE.0);
    assert!(
        states
            .iter()
            .any(|s| s.channels.iter().all(|c| c.flags & stale != 0)),
        "{}: the silence never made the channels stale",
        P::PORT
    );
    println!(
        "{}: {} states equal to sim ({} inputs, {sims} sim run(s))",
        P::PORT,
        states.len(),
        applied.len()
    );
    let (counter, per_channel) = P::COMMANDS;
    let scale = if per_channel { n as u64 } else { 1 };
    assert_eq!(
        P::counter(&stderr, counter),
        cmds.len() as u64 * scale,
        "{stderr}"
    );
    Ok(())
}

/// (3) Each malformed message is counted in its class and never applied:
/// the echo stays on the last good command until the next good one.
pub fn each_reject_class_is_counted_and_not_applied<P: Peer>() {
    let rig = P::rig("rejects", false);
    let mut peer = P::open(&rig);
    let mut run = Run::start(&rig, &[]);
    peer.connect(&mut run);
    let mut states = Vec::new();
    let n = rig.n();
    let good = peer.send_command(&vec![0.02; n]);
    wait_echo(&mut peer, &mut states, &good);
    for case in P::REJECTS {
        peer.send_malformed(case);
    }
    let from = states.len();
    wait_ticks(&mut peer, &mut states, 100);
    let after = peer.send_command(&vec![-0.02; n]);
    wait_echo(&mut peer, &mut states, &after);
    let stderr = run.stop();
    // Until the next good command, every state echoes the last good one.
    for s in &states[from..states.len() - 1] {
        for (c, ch) in s.channels.iter().enumerate() {
            assert!(
                ch.echo == P::echo_of(good.seq[c]) || ch.echo == P::echo_of(after.seq[c]),
                "{}: tick {} ch {c} echoes {}: a malformed message was applied",
                P::PORT,
                s.tick,
                ch.echo
            );
        }
    }
    let mut want: HashMap<&str, u64> = HashMap::new();
    for case in P::REJECTS {
        *want.entry(case.counter).or_default() += 1;
    }
    for (counter, count) in want {
        assert_eq!(
            P::counter(&stderr, counter),
            count,
            "{}: {counter}\n{stderr}",
            P::PORT
        );
    }
    let (counter, per_channel) = P::COMMANDS;
    assert_eq!(
        P::counter(&stderr, counter),
        2 * if per_channel { n as u64 } else { 1 },
        "{stderr}"
    );
}

/// Waits until the iceoryx2 state shows `seq` applied to channel 0, then
/// for 100 more states that it stays (the other port's older sample, still
/// held by its writer, never wins back).
fn wins(observer: &mut ShmClient, seq: u64, what: &str) {
    let t0 = Instant::now();
    let mut held = None;
    loop {
        assert!(t0.elapsed() < DEADLINE, "{what}: seq {seq} never won");
        match observer.receive_state().unwrap() {
            Some(s) => {
                let last = s.channels[0].last_seq;
                match held {
                    None if last == seq => held = Some(0),
                    None => {}
                    Some(k) => {
                        assert_eq!(last, seq, "{what}: seq {seq} lost again to {last}");
                        if k == 100 {
                            return;
                        }
                        held = Some(k + 1);
                    }
                }
            }
            None => std::thread::sleep(Duration::from_micros(200)),
        }
    }
}

/// (4) The port under test and an iceoryx2 client command the same
/// channel; whichever arrived last is applied, in both orders.
pub fn two_ports_on_one_channel_merge_by_freshest_arrival<P: Peer>() {
    let rig = P::rig("fresh", true);
    let n = rig.n();
    let mut peer = P::open(&rig);
    let mut run = Run::start(&rig, &[]);
    peer.connect(&mut run);
    actemu_shm::set_iceoryx2_log_level(actemu_shm::LogLevel::Error);
    let mut other = ShmClient::open_with_timeout(&rig.name, n, DEADLINE).expect("iceoryx2 port");
    // Sequence numbers of the two never coincide: the client's start past
    // the port's (messages for no channel change nothing).
    for _ in 0..1000 {
        other.send_command_masked(0, &vec![0.0; n]).unwrap();
    }
    let a = peer.send_command(&vec![0.03; n]);
    wins(&mut other, a.seq[0], "the port's first command");
    let b = other.send_command(&vec![-0.03; n]).unwrap();
    wins(&mut other, b.seq, "iceoryx2 after the port");
    let c = peer.send_command(&vec![0.04; n]);
    wins(&mut other, c.seq[0], "the port after iceoryx2");
    run.stop();
}

/// (5) A peer that disconnects and connects again is served again: its
/// states keep coming and its commands apply, the run going on.
pub fn a_peer_that_reconnects_is_served_again<P: Peer>() {
    let rig = P::rig("restart", false);
    let n = rig.n();
    let mut peer = P::open(&rig);
    let mut run = Run::start(&rig, &[]);
    peer.connect(&mut run);
    let mut states = Vec::new();
    let a = peer.send_command(&vec![0.02; n]);
    wait_echo(&mut peer, &mut states, &a);
    peer.restart(&mut run);
    let mut states = Vec::new();
    let b = peer.send_command(&vec![-0.02; n]);
    wait_echo(&mut peer, &mut states, &b);
    wait_ticks(&mut peer, &mut states, 300);
    let stderr = run.stop();
    assert!(!stderr.contains("HALTED"), "{stderr}");
    let (counter, per_channel) = P::COMMANDS;
    assert_eq!(
        P::counter(&stderr, counter),
        2 * if per_channel { n as u64 } else { 1 },
        "{stderr}"
    );
}

/// (6) The status line carries the port's part; SIGTERM ends the run with
/// exit 0 ([`Run::stop`] checks it) and a summary naming the port's
/// counters, which agree with what was sent.
pub fn sigterm_ends_the_run_with_exit_0_and_the_ports_counters<P: Peer>() {
    let rig = P::rig("shutdown", false);
    let n = rig.n();
    let mut peer = P::open(&rig);
    let mut run = Run::start(&rig, &[]);
    peer.connect(&mut run);
    let mut states = Vec::new();
    for i in 0..3 {
        let s = peer.send_command(&vec![0.01 * i as f64; n]);
        wait_echo(&mut peer, &mut states, &s);
    }
    if let Some(status) = P::STATUS {
        run.wait_line("with the port's status", |l| l.contains(status));
    }
    let stderr = run.stop();
    assert!(stderr.contains("stopped by signal"), "{stderr}");
    let (counter, per_channel) = P::COMMANDS;
    assert_eq!(
        P::counter(&stderr, counter),
        3 * if per_channel { n as u64 } else { 1 },
        "{stderr}"
    );
    for case in P::REJECTS {
        assert_eq!(P::counter(&stderr, case.counter), 0, "{stderr}");
    }
    if let Some(drops) = P::RING_DROPS {
        assert_eq!(P::counter(&stderr, drops), 0, "{stderr}");
    }
}

/// (7) In-process: the port opened through `PortSpec::open` on a lockstep
/// rig stepped as fast as it goes; its ring fills (the port drains it on
/// its own thread, at most once a millisecond), the drop is counted, and
/// every tick asked for is stepped.
pub fn a_full_output_ring_is_counted_and_never_blocks_the_tick<P: Peer>() {
    let Some(drops) = P::RING_DROPS else {
        panic!("{} has no output ring", P::PORT)
    };
    let rig = P::rig("ring", false);
    let loaded = actemu_runtime::rig::load(&rig.path).expect("the rig loads");
    let info = loaded.info(true);
    let spec = loaded
        .ports
        .iter()
        .find(|s| s.section() == P::PORT)
        .expect("the port is enabled");
    let mut bus = InputBus::new(rig.n());
    let stop = Arc::new(AtomicBool::new(false));
    let exec = Executive::new(loaded.build_rig(), loaded.sched);
    let mut ctx = PortContext::new(&info, &mut bus, stop, std::sync::Arc::new(Vec::new));
    let mut port = spec.open(&mut ctx).expect("the port opens");
    let (exec, _banner) = ctx.attach(exec);
    let mut driver = exec.inputs(bus.into_sampler()).into_lockstep();
    let t0 = Instant::now();
    let mut ticks = 0;
    while port.report().counter(drops).unwrap() == 0 {
        assert!(t0.elapsed() < DEADLINE, "the ring never filled");
        driver.run(1000);
        ticks += 1000;
        assert_eq!(driver.rig().tick(), ticks, "every tick stepped");
    }
    port.shutdown();
    let r = port.report();
    assert!(r.counter(drops).unwrap() > 0, "{r:?}");
    assert_ne!(r.health, actemu_core::Health::Ok, "{r:?}");
}

/// `#[test]`s of every check for one port's [`Peer`], in a module named
/// after it (`conformance::<port>::<check>`).
#[macro_export]
macro_rules! instantiate_conformance_tests {
    ($module:ident, $peer:ty, [$($check:ident),* $(,)?]) => {
        $(
            #[test]
            fn $check() {
                <$peer as $crate::conformance::Peer>::harness(
                    concat!("conformance::", stringify!($module), "::", stringify!($check)),
                    $crate::conformance::$check::<$peer>,
                );
            }
        )*
    };
}

/// Checks (1)–(6) for one port.
#[macro_export]
macro_rules! all_conformance_checks_but_the_ring {
    ($module:ident, $peer:ty) => {
        $crate::instantiate_conformance_tests!(
            $module,
            $peer,
            [
                the_state_stream_equals_sim_and_echoes_every_command_in_order,
                each_reject_class_is_counted_and_not_applied,
                two_ports_on_one_channel_merge_by_freshest_arrival,
                a_peer_that_reconnects_is_served_again,
                sigterm_ends_the_run_with_exit_0_and_the_ports_counters,
            ]
        );
    };
}

/// Every check, (1)–(7), for a port with an output ring.
#[macro_export]
macro_rules! all_conformance_checks {
    ($module:ident, $peer:ty) => {
        $crate::all_conformance_checks_but_the_ring!($module, $peer);
        $crate::instantiate_conformance_tests!(
            $module,
            $peer,
            [a_full_output_ring_is_counted_and_never_blocks_the_tick]
        );
    };
}
