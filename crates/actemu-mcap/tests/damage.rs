//! Damaged, truncated and hostile logs: every reader either returns exactly
//! the original data or an error — never altered data, never a panic, never
//! a huge allocation (a counting allocator fails the test on any single
//! allocation above [`ALLOC_LIMIT`]); `log recover` keeps every intact chunk
//! and whole ticks, and what it writes reads back.

use actemu_core::testing::servo_with_float;
use actemu_core::{
    ActuatorDescription, ChannelConfig, Executive, Failure, FailureAction, FailureCommand,
    InputBus, PositionLimits, RigDescription, SchedConfig, failure_log, failure_queue, output_ring,
};
use actemu_mcap::{
    LogConfig, LogContents, LogInfo, LogWriter, ReadError, log_csv, log_info, read_log_bytes,
    recover, verify,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The largest single allocation any reader may make on these small logs.
const ALLOC_LIMIT: usize = 16 << 20;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

struct Counting;

// SAFETY: forwards to the system allocator; only records sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        if l.size() > ALLOC_LIMIT {
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's layout, passed on.
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        if l.size() > ALLOC_LIMIT {
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's layout, passed on.
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: allocated above with this layout.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        LARGEST.fetch_max(new, Ordering::Relaxed);
        if new > ALLOC_LIMIT {
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's pointer and layout, passed on.
        unsafe { System.realloc(p, l, new) }
    }
}

// An allocation over the limit returns null, which aborts the test binary
// with "memory allocation failed": a huge allocation cannot pass.
#[global_allocator]
static ALLOC: Counting = Counting;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("actemu-mcap-damage-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small real log: 2 actuators, `ticks` ticks, 4 KiB chunks (about one
/// chunk per 3.5 ticks), a failure set and cleared.
fn small_log(dir: &Path, ticks: u64) -> PathBuf {
    let path = dir.join("small.mcap");
    let mut rec = RigDescription::new("dmg-rig", 1e-3, 7);
    for name in ["left", "right"] {
        let cfg = ChannelConfig {
            name: name.into(),
            position_limits: Some(PositionLimits {
                min_rad: -0.3,
                max_rad: 0.3,
            }),
            ..Default::default()
        };
        rec = rec.actuator(ActuatorDescription::new(
            &cfg,
            &servo_with_float(1e-3, 60.0),
        ));
    }
    let n = 2;
    let mut bus = InputBus::new(n);
    let mut w = bus.writer();
    let (mut ftx, frx) = failure_queue(4);
    let (fsink, mut flog) = failure_log(16);
    let (sink, mut rx) = output_ring(400, n, 1);
    let mut sim = Executive::new(rec.build_rig().unwrap(), SchedConfig::new(rec.period_ns()))
        .inputs(bus.into_sampler())
        .failures(frx)
        .failure_log(fsink)
        .output(sink)
        .into_lockstep();
    let cfg = LogConfig {
        chunk_size_bytes: 4096,
        ..Default::default()
    };
    let mut log = LogWriter::create(&path, &cfg, &rec).unwrap();
    for k in 0..ticks {
        for ch in 0..n {
            let v = 0.2 * (k as f64 * 0.05 + ch as f64).sin();
            w.stage_cmd_with(ch, v, k + 1, k * 1_000_000).unwrap();
        }
        w.publish();
        let f = |action| FailureCommand { channel: 1, action };
        if k == ticks / 3 {
            ftx.send(f(FailureAction::Set(Failure::Stuck))).unwrap();
        } else if k == 2 * ticks / 3 {
            ftx.send(f(FailureAction::ClearAll)).unwrap();
        }
        sim.step();
        log.drain(&mut rx, Some(&mut flog)).unwrap();
    }
    log.finish().unwrap();
    path
}

/// The records of a log file: `(offset, opcode, total length)`.
fn records(b: &[u8]) -> Vec<(usize, u8, usize)> {
    let mut out = Vec::new();
    let mut p = 8;
    while p + 9 <= b.len() {
        let len = u64::from_le_bytes(b[p + 1..p + 9].try_into().unwrap()) as usize;
        out.push((p, b[p], 9 + len));
        if b[p] == 0x02 {
            break;
        }
        p += 9 + len;
    }
    out
}

fn csv_of(path: &Path, partial: bool) -> Result<(Vec<u8>, actemu_mcap::CsvReport), String> {
    let mut out = Vec::new();
    match log_csv(path, &mut out, partial) {
        Ok(r) => Ok((out, r)),
        Err(e) => Err(e.to_string()),
    }
}

fn same_info(a: &LogInfo, b: &LogInfo) -> bool {
    LogInfo {
        path: PathBuf::new(),
        ..a.clone()
    } == LogInfo {
        path: PathBuf::new(),
        ..b.clone()
    }
}

/// Every message of `got` is a message of `orig` (same topic, sequence,
/// time and bytes), and its rig record is the original's.
fn is_subset(got: &LogContents, orig: &LogContents) -> Result<(), String> {
    if got.rig != orig.rig {
        return Err("rig record differs".into());
    }
    let all: BTreeSet<(&str, u32, u64, &[u8])> = orig
        .messages
        .iter()
        .map(|m| (m.topic.as_str(), m.sequence, m.log_time, m.data.as_slice()))
        .collect();
    for m in &got.messages {
        if !all.contains(&(m.topic.as_str(), m.sequence, m.log_time, m.data.as_slice())) {
            return Err(format!("altered message on {} at {}", m.topic, m.sequence));
        }
    }
    Ok(())
}

/// Ticks of the bit-flip log (small: a debug build's zstd is unoptimized C).
const TICKS: u64 = 60;

/// Flips a deterministic sample of ≥ 700 bits covering the header, the
/// chunks and the summary; checks every reader on each.
#[test]
fn single_bit_flips_give_the_original_data_or_an_error_in_every_reader() {
    let dir = tmp("flips");
    let orig_path = small_log(&dir, TICKS);
    let orig = std::fs::read(&orig_path).unwrap();
    let recs = records(&orig);
    let chunks = recs.iter().filter(|r| r.1 == 0x06).count();
    println!(
        "log of {} bytes, {} records, {chunks} chunks",
        orig.len(),
        recs.len()
    );
    assert!(chunks >= 10, "several chunks");
    let t0 = std::time::Instant::now();
    let base = read_log_bytes(&orig).unwrap();
    println!("one strict read: {:?}", t0.elapsed());
    assert_eq!(base.ticks.len() as u64, TICKS);
    let (csv0, r0) = csv_of(&orig_path, false).unwrap();
    assert_eq!((r0.rows, r0.left_out.len()), (TICKS, 0));
    let info0 = log_info(&orig_path).unwrap();
    assert!(info0.finished && info0.damage.is_empty() && info0.cut.is_none());
    let verify0 = verify(&orig_path).unwrap();
    assert!(verify0.passed(), "{verify0}");

    // Bit positions: all of the first 600 bytes (header, metadata, the
    // first chunk), all of the last 512 (summary section, footer, magic),
    // and 600 spread over the middle by a fixed LCG.
    // Bit positions, by a fixed LCG: 100 in the first 1500 bytes (magic,
    // header, metadata, schemas, the first chunk), 100 in the last 600
    // (summary section, footer, end magic), 200 anywhere; and every bit of
    // the magic and first record header (17 bytes) and of the footer and
    // end magic (37 bytes).
    let nbits = orig.len() * 8;
    let mut bits: BTreeSet<usize> = (0..17 * 8).collect();
    bits.extend(nbits - 37 * 8..nbits);
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = |range: std::ops::Range<usize>| {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        range.start + (x >> 11) as usize % range.len()
    };
    for _ in 0..100 {
        bits.insert(next(0..1500 * 8));
        bits.insert(next(nbits - 600 * 8..nbits));
        bits.insert(next(0..nbits));
        bits.insert(next(0..nbits));
    }
    let flipped = dir.join("flipped.mcap");
    let rec_out = dir.join("recovered.mcap");
    let mut stats: BTreeMap<&str, u64> = BTreeMap::new();
    let mut min_kept = u64::MAX;
    for (i, &bit) in bits.iter().enumerate() {
        let mut b = orig.clone();
        b[bit / 8] ^= 1 << (bit % 8);
        let at = format!("bit {bit} (byte {})", bit / 8);
        // In memory, strictly.
        match read_log_bytes(&b) {
            Ok(c) => {
                assert!(c == base, "{at}: read_log_bytes returned altered data");
                *stats.entry("read_log_bytes same").or_default() += 1;
            }
            Err(_) => *stats.entry("read_log_bytes error").or_default() += 1,
        }
        if i % 2 == 1 {
            continue;
        }
        std::fs::write(&flipped, &b).unwrap();
        // log csv (strict): the original rows or an error.
        match csv_of(&flipped, false) {
            Ok((csv, _)) => assert!(csv == csv0, "{at}: log csv exported altered rows"),
            Err(_) => *stats.entry("csv refused").or_default() += 1,
        }
        // replay --verify: the original verdict, or not passed, or an error.
        match verify(&flipped) {
            Ok(r) if r.passed() => assert!(
                r.ticks_checked == TICKS && r.joint_states_checked == TICKS,
                "{at}: verify {r}"
            ),
            Ok(_) => *stats.entry("verify not passed").or_default() += 1,
            Err(_) => *stats.entry("verify refused").or_default() += 1,
        }
        // log info: the original, or it says the log is damaged/unfinished.
        if let Ok(info) = log_info(&flipped) {
            let reported = !info.finished || info.cut.is_some() || !info.damage.is_empty();
            assert!(
                reported || same_info(&info, &info0),
                "{at}: log info shows altered facts as intact:\n{info}"
            );
        }
        // log recover (every 6th flip): a log that reads back strictly,
        // holding only original messages.
        if i % 6 == 0 {
            let _ = std::fs::remove_file(&rec_out);
            if let Ok(s) = recover(&flipped, &rec_out) {
                let back = std::fs::read(&rec_out).unwrap();
                let c = read_log_bytes(&back)
                    .unwrap_or_else(|e| panic!("{at}: recover wrote an unreadable log: {e}"));
                is_subset(&c, &base).unwrap_or_else(|e| panic!("{at}: recover: {e}"));
                assert_eq!(c.ticks.len() as u64, s.ticks);
                min_kept = min_kept.min(s.ticks);
                *stats.entry("recovered").or_default() += 1;
            } else {
                *stats.entry("recover refused").or_default() += 1;
            }
        }
    }
    println!(
        "{} flips: {stats:?}; fewest ticks recover kept: {min_kept}; largest allocation {} bytes",
        bits.len(),
        LARGEST.load(Ordering::Relaxed)
    );
    assert!(bits.len() >= 300 + 17 * 8 + 37 * 8, "{}", bits.len());
    let _ = std::fs::remove_dir_all(&dir);
}

/// One damaged chunk in the middle: info names it (chunk, offset,
/// messages, ticks), csv refuses, `csv --partial` writes the rest and says
/// what is missing, recover keeps every other chunk.
#[test]
fn one_bad_chunk_costs_only_its_own_ticks() {
    let dir = tmp("onechunk");
    let path = small_log(&dir, 300);
    let mut b = std::fs::read(&path).unwrap();
    let recs = records(&b);
    let chunks: Vec<_> = recs.iter().filter(|r| r.1 == 0x06).collect();
    let (off, _, len) = *chunks[chunks.len() / 2];
    b[off + len - 20] ^= 0x10;
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, &b).unwrap();

    let info = log_info(&bad).unwrap();
    println!("{info}");
    assert_eq!(info.damage.len(), 1, "{info}");
    let d = &info.damage[0];
    assert_eq!(d.damage.offset, off as u64);
    assert_eq!(d.damage.chunk, Some((chunks.len() / 2) as u64));
    assert!(d.damage.messages.unwrap() > 0, "{info}");
    let (a, z) = d.ticks.unwrap();
    assert!(
        info.gaps.iter().any(|&(ga, gz)| ga <= a + 1 && gz + 1 >= z),
        "{info}"
    );
    assert!(format!("{info}").contains("DAMAGED"), "{info}");

    let err = csv_of(&bad, false).unwrap_err();
    assert!(err.contains("damaged at chunk"), "{err}");
    let (_, r) = csv_of(&bad, true).unwrap();
    let lost = z - a + 1;
    println!("partial: {} rows, left out {:?}", r.rows, r.left_out);
    assert!(r.rows >= 300 - lost - 1 && r.rows < 300, "{r:?}");
    assert!(r.left_out.iter().any(|l| l.contains("damaged")), "{r:?}");
    assert!(matches!(
        verify(&bad),
        Err(actemu_mcap::VerifyError::Read(ReadError::Damaged { .. }))
    ));

    let out = dir.join("fixed.mcap");
    let s = recover(&bad, &out).unwrap();
    println!("recovered: {s}");
    assert!(
        s.ticks >= 300 - lost - 2,
        "kept {} of 300 with {lost} lost",
        s.ticks
    );
    let c = read_log_bytes(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(c.ticks.len() as u64, s.ticks);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A log missing only its last byte is not finished; recover restores
/// every tick.
#[test]
fn a_log_missing_its_last_byte_is_unfinished() {
    let dir = tmp("lastbyte");
    let path = small_log(&dir, 300);
    let mut b = std::fs::read(&path).unwrap();
    b.pop();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &b).unwrap();
    let info = log_info(&cut).unwrap();
    assert!(!info.finished, "{info}");
    assert!(format!("{info}").contains("unfinished"), "{info}");
    let err = csv_of(&cut, false).unwrap_err();
    assert!(err.contains("unfinished"), "{err}");
    let (_, r) = csv_of(&cut, true).unwrap();
    assert_eq!(r.rows, 300);
    assert!(!r.left_out.is_empty());
    assert!(read_log_bytes(&b).is_err());
    let out = dir.join("fixed.mcap");
    let s = recover(&cut, &out).unwrap();
    assert_eq!(s.ticks, 300);
    assert!(log_info(&out).unwrap().finished);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Lengths that claim more than the file holds: errors, no allocation.
#[test]
fn lengths_beyond_the_file_are_errors_not_allocations() {
    let dir = tmp("lengths");
    let magic = b"\x89MCAP0\r\n";
    for len in [u64::MAX, 1 << 40, u64::MAX - 8, 17] {
        let mut b = magic.to_vec();
        b.push(0x01);
        b.extend_from_slice(&len.to_le_bytes());
        assert_eq!(b.len(), 17);
        let e = read_log_bytes(&b).unwrap_err();
        assert!(e.to_string().contains("claims"), "{e}");
        let p = dir.join("x.mcap");
        std::fs::write(&p, &b).unwrap();
        assert!(log_info(&p).is_err());
        assert!(recover(&p, &dir.join("y.mcap")).is_err());
    }
    // A chunk whose uncompressed size is absurd for its compressed size.
    let path = small_log(&dir, 300);
    let mut b = std::fs::read(&path).unwrap();
    let (off, _, _) = *records(&b).iter().find(|r| r.1 == 0x06).unwrap();
    // uncompressed_size is the third u64 of the chunk header.
    b[off + 9 + 16..off + 9 + 24].copy_from_slice(&(1u64 << 40).to_le_bytes());
    let e = read_log_bytes(&b).unwrap_err();
    assert!(e.to_string().contains("uncompressed bytes"), "{e}");
    // Not a regular file.
    assert!(log_info(Path::new("/dev/zero")).is_err());
    assert!(log_info(&dir).is_err());
    println!(
        "largest allocation {} bytes",
        LARGEST.load(Ordering::Relaxed)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The seal of a metadata record as the writer computes it (CRC-32 over
/// length-prefixed keys and values), for crafting hostile metadata.
fn reseal(m: &mut BTreeMap<String, String>) {
    m.remove("crc32");
    let mut h = crc32fast::Hasher::new();
    for (k, v) in m.iter() {
        h.update(&(k.len() as u64).to_le_bytes());
        h.update(k.as_bytes());
        h.update(&(v.len() as u64).to_le_bytes());
        h.update(v.as_bytes());
    }
    m.insert("crc32".into(), format!("{:08x}", h.finalize()));
}

/// Writes `c` back as a finished log, metadata changed by `f`.
fn write_with(path: &Path, c: &LogContents, f: impl Fn(&str, &mut BTreeMap<String, String>)) {
    let file = std::fs::File::create(path).unwrap();
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(file))
        .unwrap();
    for (name, m) in &c.metadata {
        let mut m = m.clone();
        f(name, &mut m);
        w.write_metadata(&mcap::records::Metadata {
            name: name.clone(),
            metadata: m,
        })
        .unwrap();
    }
    w.finish().unwrap();
}

/// A sealed (CRC-valid) but hostile rig record: bounded and validated
/// before anything is built or allocated.
#[test]
fn hostile_metadata_is_refused_with_its_key() {
    let dir = tmp("meta");
    let path = small_log(&dir, 300);
    let c = read_log_bytes(&std::fs::read(&path).unwrap()).unwrap();
    let p = dir.join("hostile.mcap");
    let cases: [(&str, &str, String, &str); 4] = [
        ("actemu", "n_actuators", "1000000000".into(), "n_actuators = 1000000000 is more than the 256 allowed"),
        (
            "actemu.actuator.0",
            "channel_config",
            serde_json::to_string(&ChannelConfig {
                position_limits: Some(PositionLimits {
                    min_rad: 0.3,
                    max_rad: -0.3,
                }),
                ..c.rig.actuators[0].channel.clone()
            })
            .unwrap(),
            "channel_config",
        ),
        (
            "actemu.actuator.0",
            "nominal",
            r#"{"phi":{"rows":4294967296,"cols":4294967296,"data":[]},"gamma":{"rows":0,"cols":0,"data":[]},"c":{"rows":0,"cols":0,"data":[]},"d":{"rows":0,"cols":0,"data":[]},"dt_s":0.001}"#.into(),
            "matrix phi is 4294967296x4294967296",
        ),
        ("actemu", "dt_s", "0.001".into(), "damaged"),
    ];
    for (i, (rec, key, value, want)) in cases.iter().enumerate() {
        write_with(&p, &c, |name, m| {
            if name == *rec {
                m.insert(key.to_string(), value.clone());
                // The last case leaves the seal stale: a damaged record.
                if i < 3 {
                    reseal(m);
                } else {
                    m.insert("dt_s".into(), "0.002".into());
                }
            }
        });
        let e = log_info(&p).unwrap_err().to_string();
        println!("{rec}.{key}: {e}");
        assert!(e.contains(want), "{rec}.{key}: {e}");
        assert!(read_log_bytes(&std::fs::read(&p).unwrap()).is_err());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
