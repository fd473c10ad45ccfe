"""Offline `actemu sim` throughput (ticks x channels per second) for every
shipped rig (launch-configs/*.toml), beside scipy.signal.dlsim of the same
discrete systems in the same run, and a comparison of the outputs.

    bench/sim_throughput.py --actemu target/release/actemu [--ticks 100001]

Run it with a Python that has bench/requirements.txt (numpy, scipy, mcap);
bench/sim_throughput.sh builds actemu and does that. Per rig it:

1. writes a profile: a row every 10 ticks with a new command and load
   torque per actuator (deterministic pseudo-random values);
2. times `actemu sim` on the shipped rig (full effects chain) writing only
   its MCAP log (`--log`), and on a plant-only copy (same models, no
   limits, stops, rate limits or timeouts, no [log]) writing only the CSV
   (`--out`); the median of --repeat runs, and once with a 1-row profile
   (start-up: model build, ZOH, file I/O) to split the per-tick cost off;
3. reads the plant-only copy's discrete matrices (Phi, Gamma, C, D, x0)
   from the MCAP log's `actemu.actuator.<i>` metadata, which holds the
   exact bits `sim` ran, and times scipy.signal.dlsim of each actuator on
   the same sampled inputs (compute only: no process, no file I/O);
4. compares dlsim's outputs with the plant-only CSV (delta, delta_dot,
   delta_ddot): max |difference| / max |output| per rig. actemu's tick k
   publishes y = C x(k+1) + D u(k) (the state is advanced, then read), so
   the outputs are formed from dlsim's states one step on;
5. exports each actuator's system with `actemu model qdr --dt` (the
   Flixan .Qdr text, 12 significant digits) and says how far those matrices
   are from the log's and how far dlsim's outputs with them are from sim's.

Prints a Markdown table; --raw DIR keeps every timing as JSON there.
"""

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np
import scipy
import scipy.signal
from mcap.reader import make_reader

HOLD = 10  # ticks between profile rows


def linear_copy(rig_path: Path, out: Path) -> list[str]:
    """The rig with its models only (plant-only), as TOML at `out`."""
    rig = tomllib.loads(rig_path.read_text())
    lines = [
        "[rig]",
        f'name = "{rig["rig"]["name"]}-plant"',
        f'rate_hz = {rig["rig"]["rate_hz"]}',
    ]
    names = []
    for a in rig["actuator"]:
        f = (rig_path.parent / a["model"]["file"]).resolve()
        lines += [
            "",
            "[[actuator]]",
            f'name = "{a["name"]}"',
            f'model = {{ file = "{f}", title = "{a["model"]["title"]}" }}',
        ]
        names.append(a["name"])
    out.write_text("\n".join(lines) + "\n")
    return names


def profile(names: list[str], rate_hz: float, rows: int, path: Path, seed: int):
    """Rows 0..rows-1, row r applied at tick HOLD*r; returns u[tick, ch, 2]."""
    rng = np.random.default_rng(seed)
    cmd = 0.05 * rng.standard_normal((rows, len(names)))
    tl = 200.0 * rng.standard_normal((rows, len(names)))
    with path.open("w") as f:
        f.write("t," + ",".join(f"{n}.cmd,{n}.tl" for n in names) + "\n")
        for r in range(rows):
            # Half a tick before the row's tick: it applies at tick HOLD*r
            # ("the first tick k with k*dt >= t") whatever the rounding.
            t = 0.0 if r == 0 else (HOLD * r - 0.5) / rate_hz
            cells = ",".join(f"{float(cmd[r, i])!r},{float(tl[r, i])!r}" for i in range(len(names)))
            f.write(f"{t!r},{cells}\n")
    ticks = HOLD * (rows - 1) + 1
    u = np.empty((ticks, len(names), 2))
    u[:, :, 0] = np.repeat(cmd, HOLD, axis=0)[:ticks]
    u[:, :, 1] = np.repeat(tl, HOLD, axis=0)[:ticks]
    return u


def timed(cmd: list[str], cwd: Path) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return dt


def matrices(log: Path):
    """Per actuator (Phi, Gamma, C, D, dt, x0) from the log's metadata."""
    out = {}
    with log.open("rb") as f:
        for m in make_reader(f).iter_metadata():
            if not m.name.startswith("actemu.actuator."):
                continue
            i = int(m.metadata["index"])
            d = json.loads(m.metadata["nominal"])

            def mat(k):
                x = d[k]
                return np.array(x["data"], dtype=float).reshape(x["rows"], x["cols"])

            phi = mat("phi")
            # An empty initial state is the zero state.
            x0 = np.array(json.loads(m.metadata["initial_state"]), dtype=float)
            x0 = x0 if x0.size else np.zeros(phi.shape[0])
            out[i] = (phi, mat("gamma"), mat("c"), mat("d"), d["dt_s"], x0)
    return [out[i] for i in sorted(out)]


def qdr_matrices(actemu: Path, inp: Path, title: str, dt: float):
    """(Phi, Gamma, C, D) as `actemu model qdr --dt` exports them (Flixan
    .Qdr text, 12 significant digits)."""
    text = subprocess.run(
        [str(actemu), "model", "qdr", str(inp), "--title", title, "--dt", repr(dt)],
        capture_output=True, text=True, check=True,
    ).stdout
    mats, cur, cols = {}, None, []
    for line in text.splitlines():
        m = re.match(r"Matrix (\w)\s+Size =\s*(\d+) X\s*(\d+)", line)
        if m:
            cur = mats[m[1]] = np.zeros((int(m[2]), int(m[3])))
        elif cur is not None and "Column" in line:
            cols = [int(c) - 1 for c in re.findall(r"(\d+)-Column", line)]
        elif cur is not None and (m := re.match(r"\s*(\d+)-Row(.*)", line)):
            vals = [float(v) for v in m[2].split()]
            cur[int(m[1]) - 1, cols[: len(vals)]] = vals
    return mats["A"], mats["B"], mats["C"], mats["D"]


def simulate(phi, gam, c, d, dt, x0, u):
    """actemu's outputs of one actuator through scipy.signal.dlsim: tick k
    publishes y = C x(k+1) + D u(k) (the state is advanced first), so dlsim
    runs the inputs with one more (repeated) row and the outputs are formed
    from its states one step on."""
    ui = np.vstack([u, u[-1:]])
    _, _, x = scipy.signal.dlsim((phi, gam, c, d, dt), ui, x0=x0)
    return (x[1:] @ c.T + u @ d.T)[:, :3]


def read_csv_outputs(path: Path, n: int) -> np.ndarray:
    """delta, delta_dot, delta_ddot of every actuator: [tick, ch, 3]."""
    rows = []
    with path.open() as f:
        header = f.readline().strip().split(",")
        assert header[:2] == ["tick", "t"], header
        for line in f:
            cells = line.split(",")
            rows.append([float(cells[2 + 4 * i + j]) for i in range(n) for j in range(3)])
    return np.array(rows).reshape(len(rows), n, 3)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--actemu", required=True, type=Path)
    ap.add_argument("--rigs", default="launch-configs", type=Path)
    ap.add_argument("--ticks", type=int, default=100_001)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--raw", type=Path)
    a = ap.parse_args()
    actemu = a.actemu.resolve()
    rows_n = (a.ticks - 1) // HOLD + 1
    results = []
    with tempfile.TemporaryDirectory(prefix="actemu-sim-bench-") as tmp:
        tmp = Path(tmp)
        for rig_path in sorted(a.rigs.glob("*.toml")):
            rig_path = rig_path.resolve()
            rig = tomllib.loads(rig_path.read_text())
            rate = float(rig["rig"]["rate_hz"])
            lin = tmp / f"{rig_path.stem}-plant.toml"
            names = linear_copy(rig_path, lin)
            n = len(names)
            prof = tmp / f"{rig_path.stem}.csv"
            u = profile(names, rate, rows_n, prof, seed=len(results) + 1)
            ticks = u.shape[0]
            one = tmp / f"{rig_path.stem}-1row.csv"
            profile(names, rate, 1, one, seed=0)
            sim = [str(actemu), "-q", "sim"]
            log, out = tmp / "full.mcap", tmp / "plant.csv"
            t_full, t_plant = [], []
            for _ in range(a.repeat):
                t_full.append(
                    timed(sim + [str(rig_path), "--profile", str(prof), "--log", str(log), "--overwrite"], tmp)
                )
                t_plant.append(timed(sim + [str(lin), "--profile", str(prof), "--out", str(out)], tmp))
            start_full = timed(sim + [str(rig_path), "--profile", str(one), "--log", str(log), "--overwrite"], tmp)
            start_plant = timed(sim + [str(lin), "--profile", str(one), "--out", str(tmp / "one.csv")], tmp)
            plant_log = tmp / "plant.mcap"
            timed(sim + [str(lin), "--profile", str(prof), "--log", str(plant_log), "--overwrite"], tmp)
            systems = matrices(plant_log)
            assert len(systems) == n
            y_sim = read_csv_outputs(out, n)
            assert y_sim.shape[0] == ticks, (y_sim.shape, ticks)
            t_dlsim = []
            y_py = np.empty_like(y_sim)
            for _ in range(a.repeat):
                t0 = time.perf_counter()
                for i, (phi, gam, c, d, dt, x0) in enumerate(systems):
                    y_py[:, i, :] = simulate(phi, gam, c, d, dt, x0, u[:, i, :])
                t_dlsim.append(time.perf_counter() - t0)
            peak = np.max(np.abs(y_sim), axis=(0, 1))
            err = np.max(np.abs(y_py - y_sim), axis=(0, 1)) / peak
            # The same systems as `actemu model qdr --dt` exports them (12
            # digits): how far those matrices and their outputs are off.
            y_qdr = np.empty_like(y_sim)
            qdr_mat_err = 0.0
            for i, act in enumerate(rig["actuator"]):
                model = act["model"]
                q = qdr_matrices(actemu, rig_path.parent / model["file"], model["title"], 1.0 / rate)
                exact = systems[i][:4]
                for qm, em in zip(q, exact):
                    scale = max(np.max(np.abs(em)), 1e-300)
                    qdr_mat_err = max(qdr_mat_err, float(np.max(np.abs(qm - em)) / scale))
                y_qdr[:, i, :] = simulate(*q, systems[i][4], systems[i][5], u[:, i, :])
            qdr_err = np.max(np.abs(y_qdr - y_sim), axis=(0, 1)) / peak
            med = statistics.median
            r = {
                "rig": rig_path.stem,
                "channels": n,
                "rate_hz": rate,
                "ticks": ticks,
                "sim_full_s": t_full,
                "sim_plant_s": t_plant,
                "start_full_s": start_full,
                "start_plant_s": start_plant,
                "dlsim_s": t_dlsim,
                "rel_err": err.tolist(),
                "qdr_matrix_rel_err": qdr_mat_err,
                "qdr_rel_err": qdr_err.tolist(),
            }
            r["tc"] = ticks * n
            r["full_tc_s"] = r["tc"] / med(t_full)
            r["plant_tc_s"] = r["tc"] / med(t_plant)
            # Only when the ticks dominate the run (else the difference is noise).
            ticking = med(t_plant) - start_plant
            r["plant_tick_tc_s"] = r["tc"] / ticking if ticking > 0.2 * med(t_plant) else None
            r["dlsim_tc_s"] = r["tc"] / med(t_dlsim)
            results.append(r)
            print(f"{rig_path.stem}: done", file=sys.stderr)
    if a.raw:
        a.raw.mkdir(parents=True, exist_ok=True)
        (a.raw / "sim_throughput.json").write_text(json.dumps(results, indent=1))
    print(
        f"{a.ticks} ticks per rig, a profile row every {HOLD} ticks, median of {a.repeat}; "
        f"numpy {np.__version__}, scipy {scipy.__version__}, Python {sys.version.split()[0]}"
    )
    print(
        "| rig | ch | rate Hz | `sim`, full chain + MCAP | `sim`, plant only + CSV | same, start-up removed "
        "| scipy `dlsim` | `sim` plant / dlsim | max err / peak (δ, δ̇, δ̈) "
        "| `model qdr` matrices: rel. err, outputs' max err / peak |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|---|")
    for r in results:
        e = ", ".join(f"{x:.1e}" for x in r["rel_err"])
        ticking = "—" if r["plant_tick_tc_s"] is None else f"{r['plant_tick_tc_s'] / 1e6:.2f} M"
        print(
            f"| {r['rig']} | {r['channels']} | {r['rate_hz']:.0f} | {r['full_tc_s'] / 1e6:.2f} M "
            f"| {r['plant_tc_s'] / 1e6:.2f} M | {ticking} "
            f"| {r['dlsim_tc_s'] / 1e6:.3f} M | {r['plant_tc_s'] / r['dlsim_tc_s']:.0f}× | {e} "
            f"| {r['qdr_matrix_rel_err']:.1e}; {max(r['qdr_rel_err']):.1e} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
