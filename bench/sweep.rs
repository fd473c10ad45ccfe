//! `actemu sweep` throughput: runs per second of one grid with 1 and 2
//! worker threads (and every core, if more), against the baseline of the
//! same cases run as one `actemu sim --set …` process each (what a script
//! would do), measured in the same run. Prints a table;
//! `cargo bench --bench sweep`.
//!
//! The grid: the shipped EMA rudder rig (2 kHz), 8 × 5 = 40 cases of
//! `rudder.kpl` and `rudder.je`, 5 s of model time (10,000 ticks) each,
//! driven by a 0.05 rad step. Each configuration is timed `REPEATS` times;
//! the median is shown.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

const REPEATS: usize = 5;
const KPL: [f64; 8] = [20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0];
const JE: [f64; 5] = [40.0, 45.0, 50.0, 55.0, 60.0];

fn actemu() -> Command {
    Command::new(env!("CARGO_BIN_EXE_actemu"))
}

fn run(mut c: Command) {
    let out = c.stdout(Stdio::null()).output().expect("actemu runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time(mut f: impl FnMut()) -> f64 {
    let mut v = Vec::new();
    for _ in 0..REPEATS {
        let t = Instant::now();
        f();
        v.push(t.elapsed().as_secs_f64());
    }
    median(v)
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("actemu-bench-sweep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The shipped rig without its MCAP [log] (sweep writes no logs; the
    // baseline's sim must not either), its model file by absolute path.
    let shipped = std::fs::read_to_string(root.join("launch-configs/ema-rudder.toml")).unwrap();
    let models = root.join("launch-configs/models/");
    let mut text = String::new();
    let mut in_log = false;
    for l in shipped.lines() {
        if l.starts_with('[') {
            in_log = l.trim() == "[log]";
        }
        if !in_log {
            text.push_str(&l.replace("\"models/", &format!("\"{}", models.display())));
            text.push('\n');
        }
    }
    let rig = dir.join("rudder.toml");
    std::fs::write(&rig, text).unwrap();
    let rows: String = (0..500)
        .map(|i| format!("{},0.05\n", i as f64 * 0.01))
        .collect();
    let profile = dir.join("step.csv");
    std::fs::write(&profile, format!("t,rudder.cmd\n{rows}")).unwrap();
    let cases = KPL.len() * JE.len();
    let common = |c: &mut Command, dir: &Path| {
        c.current_dir(dir)
            .arg(&rig)
            .arg("--profile")
            .arg(&profile)
            .args(["--duration", "5"]);
    };

    // Baseline: one `sim` process per case, its CSV to /dev/null.
    let per_process = time(|| {
        for kpl in KPL {
            for je in JE {
                let mut c = actemu();
                c.arg("sim");
                common(&mut c, &dir);
                c.args(["--out", "/dev/null", "--set"])
                    .arg(format!("rudder.kpl={kpl}"))
                    .arg("--set")
                    .arg(format!("rudder.je={je}"));
                run(c);
            }
        }
    });
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut jobs = vec![1, 2];
    if cores > 2 {
        jobs.push(cores);
    }
    let sweep = |j: usize| {
        time(|| {
            let mut c = actemu();
            c.arg("sweep");
            common(&mut c, &dir);
            c.args([
                "--vary",
                "rudder.kpl=20..55:8",
                "--vary",
                "rudder.je=40..60:5",
            ])
            .args(["--jobs", &j.to_string(), "--out", "/dev/null"]);
            run(c);
        })
    };
    let timed: Vec<(usize, f64)> = jobs.iter().map(|&j| (j, sweep(j))).collect();

    println!(
        "sweep of {cases} cases × 10,000 ticks (EMA rudder, 2 kHz), median of {REPEATS}; {cores} cores"
    );
    println!("| how | wall (s) | runs/s | vs one sim process per case |\n|---|---:|---:|---:|");
    println!(
        "| `actemu sim --set …` × {cases} (baseline) | {per_process:.3} | {:.1} | 1.00 |",
        cases as f64 / per_process
    );
    for (j, t) in &timed {
        println!(
            "| `actemu sweep --jobs {j}` | {t:.3} | {:.1} | {:.2} |",
            cases as f64 / t,
            per_process / t
        );
    }
    if let (Some((_, t1)), Some((_, t2))) = (timed.first(), timed.get(1)) {
        println!("2 threads over 1: {:.2}x", t1 / t2);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
