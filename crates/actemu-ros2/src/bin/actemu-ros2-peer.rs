//! A ros2-client test peer for the actemu ROS 2 port (a separate process, as
//! the tests and the benchmark need). Refuses to run outside a private
//! loopback-only network namespace.
//!
//! ```text
//! actemu-ros2-peer scenario <prefix> <names,comma,separated> <n_commands> <rate_hz> [min_states]
//! actemu-ros2-peer listen   <prefix> <names,...> <ms> [min_clocks [min_states]]
//!     (until min_clocks /clock and min_states joint states arrived, `ms` at most)
//! actemu-ros2-peer bench    <prefix> <names,...> <n> <rate_hz>
//! actemu-ros2-peer pong     <prefix>              (raw ping-pong echo, see bench)
//! actemu-ros2-peer jscmd    <command topic> <state topic> <names,...> <position>
//!     (sensor_msgs/JointState commands, topic_based_ros2_control style: one
//!     with an unknown joint, then `position` for every joint in reverse order
//!     until a JointState on <state topic> is within 5 % of it; `REACHED` or
//!     `TIMEOUT` after 60 s)
//! actemu-ros2-peer ping     <prefix> <n_values> <n> <rate_hz>
//! ```
//!
//! `ACTEMU_PEER_STATES_RELIABLE=1` makes the state readers reliable
//! (keep-last 256), for an emulator with reliable `states_qos`.
//!
//! Output, one record per line (f64 as `to_bits` in hex so values compare
//! bit for bit): `JS <stamp_ns> <pos…> <vel…> <eff…>`, `DJS <stamp_ns>
//! <names_ok|names_bad> <recv_ns since start> <7 values per joint…>`, `DIAG <level> <name> <hardware_id>`, `RECV <stamp_ns> <wall-clock receive ns>` (before each JS), `CLOCK <ns>`, `SENT …`, `LAT <ns>`,
//! `DONE`.

use actemu_msgs::{
    RosMessage, control_msgs, diagnostic_msgs, message_type_name, rosgraph_msgs, sensor_msgs,
    std_msgs,
};
use futures::StreamExt;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, Message, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription,
};
use std::io::Write;
use std::time::{Duration, Instant};

fn qos_rel(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(100)))
}
fn qos_be(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
        .reliability_best_effort()
}

fn pub_<M: RosMessage + Message>(
    node: &mut Node,
    ns: &str,
    base: &str,
    q: QosProfile,
) -> Publisher<M> {
    let t = node
        .create_topic(&Name::new(ns, base).unwrap(), message_type_name::<M>(), &q)
        .unwrap();
    node.create_publisher(&t, Some(q)).unwrap()
}
fn sub_<M: RosMessage + Message + 'static>(
    node: &mut Node,
    ns: &str,
    base: &str,
    q: QosProfile,
) -> Subscription<M> {
    let t = node
        .create_topic(&Name::new(ns, base).unwrap(), message_type_name::<M>(), &q)
        .unwrap();
    node.create_subscription(&t, Some(q)).unwrap()
}

fn hex(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{:x}", x.to_bits()))
        .collect::<Vec<_>>()
        .join(" ")
}

fn f64s(data: Vec<f64>) -> std_msgs::Float64MultiArray {
    std_msgs::Float64MultiArray {
        data,
        ..Default::default()
    }
}

/// The command of message `i` (0-based) for channel `ch`: small, distinct,
/// exactly representable steps so the test can recognise them.
fn cmd_value(i: usize, ch: usize) -> f64 {
    ((i as f64 + 1.0) * 0.001 + ch as f64 * 0.01) * if ch.is_multiple_of(2) { 1.0 } else { -1.0 }
}

struct Out(std::io::BufWriter<std::io::Stdout>);
impl Out {
    fn line(&mut self, s: String) {
        let _ = writeln!(self.0, "{s}");
    }
}

fn main() {
    // A test tool: never in the host namespace, whatever the environment.
    if let Err(e) = actemu_ros2::netns::refuse_host_netns() {
        eprintln!("actemu-ros2-peer: {e}");
        std::process::exit(2);
    }
    let args: Vec<String> = std::env::args().skip(1).collect();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let ctx = Context::new().unwrap();
    let mut node = ctx
        .new_node(
            NodeName::new("/", &format!("peer_{}", std::process::id())).unwrap(),
            NodeOptions::new()
                .enable_rosout(false)
                .start_parameter_services(false),
        )
        .unwrap();
    let spinner = node.spinner().unwrap();
    rt.spawn(spinner.spin());
    let mut out = Out(std::io::BufWriter::new(std::io::stdout()));
    let mode = args[0].as_str();
    let prefix = args[1].clone();
    match mode {
        "scenario" | "listen" | "bench" => {
            let names: Vec<String> = args[2].split(',').map(String::from).collect();
            rt.block_on(client(
                &mut node,
                &mut out,
                mode,
                &prefix,
                &names,
                &args[3..],
            ));
        }
        "pong" => rt.block_on(pong(&mut node, &prefix)),
        "jscmd" => rt.block_on(jscmd(&mut node, &mut out, &args[1..])),
        "ping" => rt.block_on(ping(&mut node, &mut out, &prefix, &args[2..])),
        m => panic!("unknown mode {m}"),
    }
    out.line("DONE".into());
    let _ = out.0.flush();
    node.stop_spinner();
}

async fn client(
    node: &mut Node,
    out: &mut Out,
    mode: &str,
    prefix: &str,
    names: &[String],
    args: &[String],
) {
    let n = names.len();
    let cmd = pub_::<std_msgs::Float64MultiArray>(node, prefix, "commands", qos_rel(10));
    let named = pub_::<control_msgs::MultiDOFCommand>(node, prefix, "commands_named", qos_rel(10));
    let load = pub_::<std_msgs::Float64MultiArray>(node, prefix, "load_torque", qos_rel(10));
    let fail = pub_::<std_msgs::String>(node, prefix, "set_failure", qos_rel(10));
    // ACTEMU_PEER_STATES_RELIABLE=1: reliable state readers, for an
    // emulator whose `states_qos` is reliable (a test that needs every tick).
    let states_q = if std::env::var_os("ACTEMU_PEER_STATES_RELIABLE").is_some_and(|v| v == "1") {
        qos_rel(256)
    } else {
        qos_be(64)
    };
    let js = sub_::<sensor_msgs::JointState>(node, prefix, "joint_states", states_q.clone());
    let djs =
        sub_::<control_msgs::DynamicJointState>(node, prefix, "dynamic_joint_states", states_q);
    let diag = sub_::<diagnostic_msgs::DiagnosticArray>(node, "/", "diagnostics", qos_rel(10));
    let clock = sub_::<rosgraph_msgs::Clock>(node, "/", "clock", qos_be(10));
    // Matching first, so nothing sent is lost to discovery.
    cmd.wait_for_subscription(node).await;
    named.wait_for_subscription(node).await;
    load.wait_for_subscription(node).await;
    fail.wait_for_subscription(node).await;
    js.wait_for_publisher(node).await;
    djs.wait_for_publisher(node).await;

    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<String>();
    let start = Instant::now();
    let clocks_seen = std::sync::atomic::AtomicUsize::new(0);
    let states_seen = std::sync::atomic::AtomicUsize::new(0);
    // The load torques the scenario sent, and whether a state carried them
    // (the scenario ends on that event, not after a fixed wait).
    let load_sent: std::sync::Mutex<Vec<f64>> = std::sync::Mutex::new(Vec::new());
    let load_seen = std::sync::atomic::AtomicBool::new(false);
    // The receiving side runs concurrently with the sender script.
    let recv = async {
        let s1 = js.async_stream();
        let s2 = djs.async_stream();
        let s3 = diag.async_stream();
        let s4 = clock.async_stream();
        futures::pin_mut!(s1, s2, s3, s4);
        loop {
            tokio::select! {
                Some(Ok((m, _))) = s1.next() => {
                    states_seen.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let st = m.header.stamp.to_nanos();
                    let at = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map_or(0, |d| d.as_nanos() as i64);
                    let _ = tx.send(format!("RECV {st} {at}"));
                    let _ = tx.send(format!("JS {st} {} {} {}", hex(&m.position), hex(&m.velocity), hex(&m.effort)));
                }
                Some(Ok((m, _))) = s2.next() => {
                    let st = m.header.stamp.to_nanos();
                    let v: Vec<f64> = m.interface_values.iter().flat_map(|iv| iv.values.clone()).collect();
                    let ok = m.joint_names == names;
                    if let Ok(want) = load_sent.lock()
                        && !want.is_empty()
                        && (0..n).all(|c| v.get(c * 7 + 4) == want.get(c))
                    {
                        load_seen.store(true, std::sync::atomic::Ordering::Relaxed);
                    }
                    let t = start.elapsed().as_nanos();
                    let _ = tx.send(format!("DJS {st} {} {t} {}", if ok { "names_ok" } else { "names_bad" }, hex(&v)));
                }
                Some(Ok((m, _))) = s3.next() => {
                    for s in m.status { let _ = tx.send(format!("DIAG {} {} {}", s.level, s.name.replace(' ', "_"), if s.hardware_id.is_empty() { "-".into() } else { s.hardware_id.replace(' ', "_") })); }
                }
                Some(Ok((m, _))) = s4.next() => {
                    clocks_seen.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let _ = tx.send(format!("CLOCK {}", m.clock.to_nanos()));
                }
                else => break,
            }
        }
    };
    let script = async {
        match mode {
            "listen" => {
                // Until the events the test needs (min_clocks /clock
                // messages and min_states joint states), with `ms` as a
                // generous deadline; with neither, for `ms`.
                let ms: u64 = args[0].parse().unwrap();
                let min_clocks: Option<usize> = args.get(1).map(|a| a.parse().unwrap());
                let min_states: Option<usize> = args.get(2).map(|a| a.parse().unwrap());
                let deadline = Instant::now() + Duration::from_millis(ms);
                let load = |c: &std::sync::atomic::AtomicUsize| {
                    c.load(std::sync::atomic::Ordering::Relaxed)
                };
                while Instant::now() < deadline {
                    if (min_clocks.is_some() || min_states.is_some())
                        && min_clocks.is_none_or(|m| load(&clocks_seen) >= m)
                        && min_states.is_none_or(|m| load(&states_seen) >= m)
                    {
                        break;
                    }
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
            }
            "scenario" => {
                let count: usize = args[0].parse().unwrap();
                let rate: f64 = args[1].parse().unwrap();
                let period = Duration::from_secs_f64(1.0 / rate);
                for i in 0..count {
                    let v: Vec<f64> = (0..n).map(|ch| cmd_value(i, ch)).collect();
                    println!("SENT cmd {i} {}", hex(&v));
                    cmd.publish(f64s(v)).unwrap();
                    tokio::time::sleep(period).await;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
                // Named: the actuators in reverse order, all but the first.
                let sel: Vec<usize> = (1..n).rev().collect();
                for j in 0..3 {
                    let m = control_msgs::MultiDOFCommand {
                        dof_names: sel.iter().map(|&c| names[c].clone()).collect(),
                        values: sel
                            .iter()
                            .map(|&c| 0.05 + 0.01 * (j as f64) + c as f64 * 1e-3)
                            .collect(),
                        values_dot: vec![],
                    };
                    println!("SENT named {j} {}", hex(&m.values));
                    named.publish(m).unwrap();
                    tokio::time::sleep(period).await;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
                // Bad input, each must be rejected whole.
                cmd.publish(f64s(vec![0.3; n + 1])).unwrap();
                load.publish(f64s(vec![1.0; n.saturating_sub(1)])).unwrap();
                named
                    .publish(control_msgs::MultiDOFCommand {
                        dof_names: vec![names[0].clone(), "no_such_actuator".into()],
                        values: vec![0.3, 0.3],
                        values_dot: vec![],
                    })
                    .unwrap();
                named
                    .publish(control_msgs::MultiDOFCommand {
                        dof_names: vec![names[0].clone()],
                        values: vec![0.3, 0.3],
                        values_dot: vec![],
                    })
                    .unwrap();
                tokio::time::sleep(Duration::from_millis(100)).await;
                let tl: Vec<f64> = (0..n).map(|ch| 0.5 * (ch as f64 + 1.0)).collect();
                println!("SENT load 0 {}", hex(&tl));
                *load_sent.lock().unwrap() = tl.clone();
                load.publish(f64s(tl)).unwrap();
                tokio::time::sleep(Duration::from_millis(100)).await;
                fail.publish(std_msgs::String {
                    data: format!("{} stuck", names[0]),
                })
                .unwrap();
                tokio::time::sleep(Duration::from_millis(100)).await;
                fail.publish(std_msgs::String {
                    data: format!("{} clear", names[0]),
                })
                .unwrap();
                fail.publish(std_msgs::String {
                    data: "no_such_actuator stuck".into(),
                })
                .unwrap();
                tokio::time::sleep(Duration::from_millis(300)).await;
                // Until a state carries the load torques (30 s deadline): on
                // a loaded machine a reliable sample can take longer than
                // the waits above.
                // Then until min_states joint states arrived in all.
                let min_states: usize = args.get(2).map_or(0, |a| a.parse().unwrap());
                let deadline = Instant::now() + Duration::from_secs(60);
                while !(load_seen.load(std::sync::atomic::Ordering::Relaxed)
                    && states_seen.load(std::sync::atomic::Ordering::Relaxed) >= min_states)
                    && Instant::now() < deadline
                {
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            "bench" => {
                // Command i carries value v_i on every channel; its latency is
                // publish → the first dynamic joint state whose "command"
                // interface equals v_i (measured by the receive loop below).
                let count: usize = args[0].parse().unwrap();
                let rate: f64 = args[1].parse().unwrap();
                let period = Duration::from_secs_f64(1.0 / rate);
                let mut next = Instant::now();
                for i in 0..count {
                    let v = 1e-6 * (i as f64 + 1.0);
                    let t = start.elapsed().as_nanos();
                    println!("SENT bench {i} {t}");
                    cmd.publish(f64s(vec![v; n])).unwrap();
                    next += period;
                    tokio::time::sleep_until(next.into()).await;
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            _ => unreachable!(),
        }
    };
    tokio::select! {
        _ = recv => {}
        _ = script => {}
    }
    while let Ok(l) = rx.try_recv() {
        out.line(l);
    }
}

fn split_topic(t: &str) -> (&str, &str) {
    match t.rsplit_once('/') {
        Some(("", b)) => ("/", b),
        Some((ns, b)) => (ns, b),
        None => ("/", t),
    }
}

async fn jscmd(node: &mut Node, out: &mut Out, args: &[String]) {
    let (cns, cb) = split_topic(&args[0]);
    let (sns, sb) = split_topic(&args[1]);
    let names: Vec<String> = args[2].split(',').map(String::from).collect();
    let target: f64 = args[3].parse().unwrap();
    let cmd = pub_::<sensor_msgs::JointState>(node, cns, cb, qos_rel(10));
    let st = sub_::<sensor_msgs::JointState>(node, sns, sb, qos_be(64));
    cmd.wait_for_subscription(node).await;
    st.wait_for_publisher(node).await;
    let js = |name: Vec<String>, position: Vec<f64>| sensor_msgs::JointState {
        name,
        position,
        ..Default::default()
    };
    cmd.publish(js(vec!["no_such_joint".into()], vec![target]))
        .unwrap();
    let rev: Vec<String> = names.iter().rev().cloned().collect();
    let s = st.async_stream();
    futures::pin_mut!(s);
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut resend = tokio::time::interval(Duration::from_millis(20));
    while Instant::now() < deadline {
        tokio::select! {
            _ = resend.tick() => {
                cmd.publish(js(rev.clone(), vec![target; rev.len()])).unwrap();
            }
            Some(Ok((m, _))) = s.next() => {
                if m.name == names && m.position.iter().all(|p| (p - target).abs() < 0.05 * target.abs()) {
                    out.line(format!("REACHED {}", hex(&m.position)));
                    return;
                }
            }
        }
    }
    out.line("TIMEOUT".into());
}

/// Raw ros2-client echo for the baseline: Float64MultiArray in on
/// `<prefix>/ping`, a JointState with position = data out on `<prefix>/pong`.
async fn pong(node: &mut Node, prefix: &str) {
    let sub = sub_::<std_msgs::Float64MultiArray>(node, prefix, "ping", qos_rel(10));
    let p = pub_::<sensor_msgs::JointState>(node, prefix, "pong", qos_be(5));
    let s = sub.async_stream();
    futures::pin_mut!(s);
    while let Some(r) = s.next().await {
        if let Ok((m, _)) = r {
            let n = m.data.len();
            let _ = p.publish(sensor_msgs::JointState {
                name: (0..n).map(|i| format!("a{i}")).collect(),
                position: m.data,
                velocity: vec![0.0; n],
                effort: vec![0.0; n],
                ..Default::default()
            });
        }
    }
}

async fn ping(node: &mut Node, out: &mut Out, prefix: &str, args: &[String]) {
    let n_values: usize = args[0].parse().unwrap();
    let count: usize = args[1].parse().unwrap();
    let rate: f64 = args[2].parse().unwrap();
    let p = pub_::<std_msgs::Float64MultiArray>(node, prefix, "ping", qos_rel(10));
    let sub = sub_::<sensor_msgs::JointState>(node, prefix, "pong", qos_be(64));
    p.wait_for_subscription(node).await;
    sub.wait_for_publisher(node).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let start = Instant::now();
    let sent: std::cell::RefCell<Vec<u128>> = std::cell::RefCell::new(vec![0; count]);
    let lat: std::cell::RefCell<Vec<u128>> = std::cell::RefCell::new(Vec::new());
    let period = Duration::from_secs_f64(1.0 / rate);
    let send = async {
        let mut next = Instant::now();
        for i in 0..count {
            sent.borrow_mut()[i] = start.elapsed().as_nanos();
            let _ = p.publish(f64s(vec![i as f64 + 1.0; n_values]));
            next += period;
            tokio::time::sleep_until(next.into()).await;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    let recv = async {
        let s = sub.async_stream();
        futures::pin_mut!(s);
        while let Some(r) = s.next().await {
            if let Ok((m, _)) = r {
                let i = m.position[0] as usize - 1;
                let t = start.elapsed().as_nanos();
                lat.borrow_mut().push(t - sent.borrow()[i]);
            }
        }
    };
    tokio::select! { _ = send => {}, _ = recv => {} }
    for l in lat.borrow().iter() {
        out.line(format!("LAT {l}"));
    }
}
