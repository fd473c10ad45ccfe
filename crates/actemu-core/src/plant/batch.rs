//! Plants of one state size stepped together, structure of arrays.
//!
//! [`PlantBatch`] holds the plants of several channels that share a
//! fixed-size kernel (3 to 12 states) lane by lane: `phi[j][i][l]` is
//! `Φ[i][j]` of the plant in lane `l`, so the innermost loop of every sum
//! runs across channels with no dependency between them and the compiler
//! vectorises it on stable Rust (no `std::simd`). Each lane forms its sums
//! in exactly the order [`Plant::step`] does (`Γu`, then `Φ[i][0]x[0]`,
//! `Φ[i][1]x[1]`, …; Rust never contracts `a * b + c` into an FMA), so
//! every output bit equals the one-by-one step's.
//!
//! Measured in `bench/plant_step.rs` ("Batched across channels") against
//! the one-by-one step and the FLOP floor in the same run.

use super::{Kernel, Mats, Plant};

/// Channels per chunk: the innermost loop's trip count. Four f64 fill one
/// AVX register or two SSE2 ones (the baseline x86-64 target), enough
/// independent work to hide the add latency.
const LANES: usize = 4;

/// The inputs, states and outputs of [`PlantBatch::step_plants`], lane
/// by lane in the chunks' own layout. The caller writes and reads single
/// lanes well before and after the step, and the step reads and writes
/// whole rows: copying a state into the lanes right before the step made
/// the step's wide loads wait for four narrow stores still in flight (a
/// store-forwarding stall, the hottest instruction in `perf`).
#[derive(Debug, Clone)]
pub(crate) struct LaneIo {
    /// The kernel's states.
    n: usize,
    u: Vec<[[f64; LANES]; 2]>,
    /// `n` rows per chunk: `x[chunk · n + j][lane]`.
    x: Vec<[f64; LANES]>,
    y: Vec<[[f64; LANES]; 3]>,
}

impl LaneIo {
    /// Room for the lanes of `batch`.
    pub(crate) fn new(batch: &PlantBatch) -> LaneIo {
        let chunks = batch.n_plants.div_ceil(LANES);
        let n = batch.kernel_states;
        LaneIo {
            n,
            u: vec![[[0.0; LANES]; 2]; chunks],
            x: vec![[0.0; LANES]; chunks * n],
            y: vec![[[0.0; LANES]; 3]; chunks],
        }
    }

    /// Sets lane `i`'s input `[δc, TL]` and state (the plant's whole
    /// kernel-size state, [`Plant::kernel_state`]).
    #[inline]
    pub(crate) fn set(&mut self, i: usize, u: [f64; 2], x: &[f64]) {
        let (c, l) = (i / LANES, i % LANES);
        self.u[c][0][l] = u[0];
        self.u[c][1][l] = u[1];
        let rows = &mut self.x[c * self.n..(c + 1) * self.n];
        for (row, v) in rows.iter_mut().zip(x) {
            row[l] = *v;
        }
    }

    /// Lane `i`'s output `[δ, δ̇, δ̈]` of the last step; its new state goes
    /// to `x` (the plant's [`Plant::kernel_state_mut`]).
    #[inline]
    pub(crate) fn get(&self, i: usize, x: &mut [f64]) -> [f64; 3] {
        let (c, l) = (i / LANES, i % LANES);
        let rows = &self.x[c * self.n..(c + 1) * self.n];
        for (v, row) in x.iter_mut().zip(rows) {
            *v = row[l];
        }
        let y = &self.y[c];
        [y[0][l], y[1][l], y[2][l]]
    }

    /// Lane `i`'s output alone (a lane whose state is not taken back).
    #[inline]
    pub(crate) fn output(&self, i: usize) -> [f64; 3] {
        let (c, l) = (i / LANES, i % LANES);
        let y = &self.y[c];
        [y[0][l], y[1][l], y[2][l]]
    }
}

/// Why plants cannot be batched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PlantBatchError {
    /// No plant was given.
    #[error("a plant batch needs at least one plant")]
    Empty,
    /// The plant at `index` has no fixed-size kernel (more than 12 states).
    #[error("plant {index} has {n_states} states; batches hold 3 to 12")]
    NotFixedSize {
        /// Position in the slice given.
        index: usize,
        /// Its states.
        n_states: usize,
    },
    /// The plant at `index` runs a kernel of another size than plant 0.
    #[error("plant {index} runs a {got}-state kernel, plant 0 a {expected}-state one")]
    SizeMismatch {
        /// Position in the slice given.
        index: usize,
        /// Its kernel's size.
        got: usize,
        /// Plant 0's kernel size.
        expected: usize,
    },
}

/// Lane `l` of every array belongs to channel `chunk · LANES + l`.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Chunk<const N: usize> {
    x: [[f64; LANES]; N],
    phi_t: [[[f64; LANES]; N]; N],
    gamma_t: [[[f64; LANES]; N]; 2],
    c_t: [[[f64; LANES]; 3]; N],
    d_t: [[[f64; LANES]; 3]; 2],
}

// Index loops with compile-time bounds are the point of this kernel.
#[allow(clippy::needless_range_loop)]
impl<const N: usize> Chunk<N> {
    fn zero() -> Self {
        Chunk {
            x: [[0.0; LANES]; N],
            phi_t: [[[0.0; LANES]; N]; N],
            gamma_t: [[[0.0; LANES]; N]; 2],
            c_t: [[[0.0; LANES]; 3]; N],
            d_t: [[[0.0; LANES]; 3]; 2],
        }
    }

    /// Copies one plant's matrices into lane `l`.
    fn load_lane(&mut self, l: usize, m: &Mats<N>) {
        for j in 0..N {
            for i in 0..N {
                self.phi_t[j][i][l] = m.phi_t[j][i];
            }
            for r in 0..3 {
                self.c_t[j][r][l] = m.c_t[j][r];
            }
        }
        for k in 0..2 {
            for i in 0..N {
                self.gamma_t[k][i][l] = m.gamma_t[k][i];
            }
            for r in 0..3 {
                self.d_t[k][r][l] = m.d_t[k][r];
            }
        }
    }

    /// `x ← Φx + Γu`, `y = Cx + Du` in every lane, each lane in the
    /// scalar kernel's order. The rows of `Φx` go `ROWS` at a time, so the
    /// accumulators stay in registers at every size (all N rows at once
    /// spilled at 12 states).
    #[inline(always)]
    fn step(&mut self, u0: &[f64; LANES], u1: &[f64; LANES]) -> [[f64; LANES]; 3] {
        let Chunk {
            x,
            phi_t,
            gamma_t,
            c_t,
            d_t,
        } = self;
        kernel(phi_t, gamma_t, c_t, d_t, x, u0, u1)
    }

    /// [`Chunk::step`] on the state `x` instead of the chunk's own.
    #[inline(always)]
    fn step_on(
        &self,
        x: &mut [[f64; LANES]; N],
        u0: &[f64; LANES],
        u1: &[f64; LANES],
    ) -> [[f64; LANES]; 3] {
        kernel(&self.phi_t, &self.gamma_t, &self.c_t, &self.d_t, x, u0, u1)
    }
}

/// The body of [`Chunk::step`]: the chunk's matrices on the lanes' state `x`.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn kernel<const N: usize>(
    phi_t: &[[[f64; LANES]; N]; N],
    gamma_t: &[[[f64; LANES]; N]; 2],
    c_t: &[[[f64; LANES]; 3]; N],
    d_t: &[[[f64; LANES]; 3]; 2],
    x: &mut [[f64; LANES]; N],
    u0: &[f64; LANES],
    u1: &[f64; LANES],
) -> [[f64; LANES]; 3] {
    const ROWS: usize = 4;
    let mut next = [[0.0; LANES]; N];
    let mut i0 = 0;
    while i0 < N {
        let rows = (N - i0).min(ROWS);
        let mut acc = [[0.0; LANES]; ROWS];
        for r in 0..rows {
            for l in 0..LANES {
                acc[r][l] = gamma_t[0][i0 + r][l] * u0[l] + gamma_t[1][i0 + r][l] * u1[l];
            }
        }
        for j in 0..N {
            let xj = x[j];
            for r in 0..rows {
                for l in 0..LANES {
                    acc[r][l] += phi_t[j][i0 + r][l] * xj[l];
                }
            }
        }
        next[i0..i0 + rows].copy_from_slice(&acc[..rows]);
        i0 += ROWS;
    }
    *x = next;
    let mut y = [[0.0; LANES]; 3];
    for r in 0..3 {
        for l in 0..LANES {
            y[r][l] = d_t[0][r][l] * u0[l] + d_t[1][r][l] * u1[l];
        }
    }
    for j in 0..N {
        for r in 0..3 {
            for l in 0..LANES {
                y[r][l] += c_t[j][r][l] * next[j][l];
            }
        }
    }
    y
}

/// Steps the first `n` lanes of `chunks` (inputs `u`, outputs `y`).
#[inline(always)]
fn step_chunks<const N: usize>(
    chunks: &mut [Chunk<N>],
    n: usize,
    u: &[[f64; 2]],
    y: &mut [[f64; 3]],
) {
    for (k, chunk) in chunks.iter_mut().enumerate() {
        let base = k * LANES;
        let lanes = (n - base).min(LANES);
        let (mut u0, mut u1) = ([0.0; LANES], [0.0; LANES]);
        for l in 0..lanes {
            u0[l] = u[base + l][0];
            u1[l] = u[base + l][1];
        }
        let yy = chunk.step(&u0, &u1);
        for l in 0..lanes {
            y[base + l] = [yy[0][l], yy[1][l], yy[2][l]];
        }
    }
}

/// [`step_chunks`] compiled for 256-bit AVX registers (one register per
/// four lanes). Same IEEE multiplies and adds, so the same bits: Rust
/// never fuses them into FMAs, whatever the target features.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn step_chunks_avx<const N: usize>(
    chunks: &mut [Chunk<N>],
    n: usize,
    u: &[[f64; 2]],
    y: &mut [[f64; 3]],
) {
    step_chunks(chunks, n, u, y)
}

/// Steps every chunk of `chunks` on the states and inputs in `io`
/// ([`PlantBatch::step_plants`]).
#[inline(always)]
fn step_chunks_on<const N: usize>(chunks: &[Chunk<N>], io: &mut LaneIo) {
    let xs = io.x.chunks_exact_mut(N);
    for (((chunk, u), x), y) in chunks.iter().zip(&io.u).zip(xs).zip(&mut io.y) {
        let x: &mut [[f64; LANES]; N] = x.try_into().expect("N rows per chunk");
        *y = chunk.step_on(x, &u[0], &u[1]);
    }
}

/// [`step_chunks_on`] compiled for AVX, as [`step_chunks_avx`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn step_chunks_on_avx<const N: usize>(chunks: &[Chunk<N>], io: &mut LaneIo) {
    step_chunks_on(chunks, io)
}

/// True if this CPU runs [`step_chunks_avx`].
fn has_avx() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The plants of one kernel size, `LANES` to a chunk, with each lane's
/// nominal and float matrices kept aside: a lane that switches variant has
/// its coefficients copied in once, so the step itself never selects.
#[derive(Debug, Clone)]
struct Group<const N: usize> {
    chunks: Vec<Chunk<N>>,
    nominal: Vec<Mats<N>>,
    float: Vec<Option<Mats<N>>>,
    /// The variant each lane's coefficients are now.
    on_float: Vec<bool>,
    /// Step with 256-bit registers (detected once, at construction).
    avx: bool,
}

impl<const N: usize> Group<N> {
    fn new(fixed: &[&super::Fixed<N>]) -> Self {
        let mut chunks = vec![Chunk::zero(); fixed.len().div_ceil(LANES)];
        for (c, f) in fixed.iter().enumerate() {
            let chunk = &mut chunks[c / LANES];
            chunk.load_lane(c % LANES, &f.nominal);
            for j in 0..N {
                chunk.x[j][c % LANES] = f.x[j];
            }
        }
        Group {
            chunks,
            nominal: fixed.iter().map(|f| f.nominal).collect(),
            float: fixed.iter().map(|f| f.float).collect(),
            on_float: vec![false; fixed.len()],
            avx: has_avx(),
        }
    }

    /// Brings lane `c`'s coefficients to the variant `float` asks for
    /// (nominal if it has no float variant, as [`Plant::step`] does).
    #[cold]
    fn switch(&mut self, c: usize, float: bool) {
        self.on_float[c] = float;
        let m = match (&self.float[c], float) {
            (Some(f), true) => f,
            _ => &self.nominal[c],
        };
        self.chunks[c / LANES].load_lane(c % LANES, m);
    }

    fn step(&mut self, u: &[[f64; 2]], float: &[bool], y: &mut [[f64; 3]]) {
        let n = self.on_float.len();
        self.switch_all(float);
        #[cfg(target_arch = "x86_64")]
        if self.avx {
            // SAFETY: `avx` is true only if the CPU was detected to have AVX.
            unsafe { step_chunks_avx(&mut self.chunks, n, u, y) };
            return;
        }
        step_chunks(&mut self.chunks, n, u, y)
    }

    /// Brings every lane's coefficients to the variant `float` asks for.
    #[inline]
    fn switch_all(&mut self, float: &[bool]) {
        let n = self.on_float.len();
        for (c, &f) in float.iter().enumerate().take(n) {
            if f != self.on_float[c] {
                self.switch(c, f);
            }
        }
    }

    /// [`PlantBatch::step_plants`].
    fn step_plants(&mut self, io: &mut LaneIo, float: &[bool]) {
        self.switch_all(float);
        #[cfg(target_arch = "x86_64")]
        if self.avx {
            // SAFETY: `avx` is true only if the CPU was detected to have AVX.
            unsafe { step_chunks_on_avx(&self.chunks, io) };
            return;
        }
        step_chunks_on(&self.chunks, io)
    }

    fn get_state(&self, c: usize, out: &mut [f64]) {
        let chunk = &self.chunks[c / LANES];
        for (j, o) in out.iter_mut().enumerate() {
            *o = chunk.x[j][c % LANES];
        }
    }

    fn set_state(&mut self, c: usize, x: &[f64]) {
        let chunk = &mut self.chunks[c / LANES];
        for (j, v) in x.iter().enumerate() {
            chunk.x[j][c % LANES] = *v;
        }
    }
}

macro_rules! batch_kernels {
    ($($v:ident = $n:literal),* $(,)?) => {
        #[derive(Debug, Clone)]
        enum Groups {
            $($v(Group<$n>),)*
        }

        impl Groups {
            fn new(plants: &[&Plant]) -> Result<Groups, PlantBatchError> {
                let first = plants.first().ok_or(PlantBatchError::Empty)?;
                let size = |index: usize, p: &Plant| match &p.kernel {
                    $(Kernel::$v(_) => Ok($n),)*
                    Kernel::Flat(_) => Err(PlantBatchError::NotFixedSize {
                        index,
                        n_states: p.n_states(),
                    }),
                };
                let expected = size(0, first)?;
                for (index, p) in plants.iter().enumerate() {
                    let got = size(index, p)?;
                    if got != expected {
                        return Err(PlantBatchError::SizeMismatch { index, got, expected });
                    }
                }
                Ok(match &first.kernel {
                    $(Kernel::$v(_) => Groups::$v(Group::new(
                        &plants
                            .iter()
                            .map(|p| match &p.kernel {
                                Kernel::$v(k) => &**k,
                                _ => unreachable!("sizes checked above"),
                            })
                            .collect::<Vec<_>>(),
                    )),)*
                    Kernel::Flat(_) => unreachable!("sizes checked above"),
                })
            }
            fn step(&mut self, u: &[[f64; 2]], float: &[bool], y: &mut [[f64; 3]]) {
                match self {
                    $(Groups::$v(g) => g.step(u, float, y),)*
                }
            }
            fn step_plants(&mut self, io: &mut LaneIo, float: &[bool]) {
                match self {
                    $(Groups::$v(g) => g.step_plants(io, float),)*
                }
            }
            fn get_state(&self, c: usize, out: &mut [f64]) {
                match self {
                    $(Groups::$v(g) => g.get_state(c, out),)*
                }
            }
            fn set_state(&mut self, c: usize, x: &[f64]) {
                match self {
                    $(Groups::$v(g) => g.set_state(c, x),)*
                }
            }
            #[cfg(test)]
            fn set_avx(&mut self, on: bool) {
                match self {
                    $(Groups::$v(g) => g.avx = on && has_avx(),)*
                }
            }
        }
    };
}

batch_kernels!(
    N4 = 4,
    N5 = 5,
    N6 = 6,
    N7 = 7,
    N8 = 8,
    N9 = 9,
    N10 = 10,
    N11 = 11,
    N12 = 12
);

/// Plants of one kernel size stepped together, lane by lane across
/// channels, bit for bit as [`Plant::step`] steps each alone.
///
/// Built from plants that share a fixed-size kernel (the same number of
/// states, 4 to 12, or 3 and 4 together: 3 runs zero-padded in the
/// 4-state kernel). Lane `i` is `plants[i]`, starting from its state.
///
/// # Real-time
/// [`PlantBatch::step`] is allocation-free and lock-free, O(n²) per plant;
/// a lane whose float flag changes since the last step has its
/// coefficients copied in once (O(n²), only on the change).
///
/// ```
/// use actemu_core::{Plant, PlantBatch};
/// use actemu_core::testing::random_model;
/// let specs: Vec<_> = (0..5).map(|s| random_model(6, 1e-3, s)).collect();
/// let mut alone: Vec<Plant> = specs.iter().map(Plant::new).collect::<Result<_, _>>()?;
/// let mut batch = PlantBatch::new(&alone)?;
/// let u = [[0.1, 0.0]; 5];
/// let mut y = [[0.0; 3]; 5];
/// batch.step(&u, &[false; 5], &mut y);
/// for (p, y) in alone.iter_mut().zip(&y) {
///     assert_eq!(p.step(false, [0.1, 0.0]), *y);
/// }
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct PlantBatch {
    groups: Groups,
    n_plants: usize,
    kernel_states: usize,
}

impl PlantBatch {
    /// Copies `plants` (matrices and state) into lanes; refuses an empty
    /// slice, a plant without a fixed-size kernel, or mixed kernel sizes.
    pub fn new(plants: &[Plant]) -> Result<PlantBatch, PlantBatchError> {
        PlantBatch::of(&plants.iter().collect::<Vec<_>>())
    }

    /// [`PlantBatch::new`] of plants held elsewhere (the rig's channels).
    pub(crate) fn of(plants: &[&Plant]) -> Result<PlantBatch, PlantBatchError> {
        let groups = Groups::new(plants)?;
        Ok(PlantBatch {
            kernel_states: plants[0].kernel.state().len(),
            groups,
            n_plants: plants.len(),
        })
    }

    /// Number of plants (lanes in use).
    pub fn len(&self) -> usize {
        self.n_plants
    }

    /// Always false: a batch holds at least one plant.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Steps every plant: plant `i` with input `u[i]`, its float variant if
    /// `float[i]`, output to `y[i]` (what `Plant::step(float[i], u[i])`
    /// returns, bit for bit).
    ///
    /// # Panics
    /// If a slice is shorter than [`PlantBatch::len`].
    pub fn step(&mut self, u: &[[f64; 2]], float: &[bool], y: &mut [[f64; 3]]) {
        let n = self.n_plants;
        self.groups.step(&u[..n], &float[..n], &mut y[..n]);
    }

    /// Steps every lane on the input and state in `io` (set lane by lane
    /// with [`LaneIo::set`] from each channel's own plant, and taken back
    /// with [`LaneIo::get`]) instead of the state held in the lanes: what
    /// [`PlantBatch::step`] does to the same numbers, bit for bit. The
    /// plants keep their own state, so a lane whose state is not taken
    /// back (a `stuck` channel) is left as it was.
    ///
    /// # Panics
    /// If `float` is shorter than [`PlantBatch::len`], or `io` was made
    /// for another batch size.
    pub(crate) fn step_plants(&mut self, io: &mut LaneIo, float: &[bool]) {
        let n = self.n_plants;
        assert!(
            io.n == self.kernel_states && io.u.len() == n.div_ceil(LANES),
            "lane buffers of another batch"
        );
        self.groups.step_plants(io, &float[..n]);
    }

    /// The kernel's number of states (4 for a batch of 3-state plants).
    pub fn kernel_states(&self) -> usize {
        self.kernel_states
    }

    /// Copies plant `i`'s state into `out`: its first
    /// `min(out.len(), kernel_states)` entries (a 3-state plant's fourth,
    /// padding, state is always 0).
    ///
    /// # Panics
    /// If `i` is out of range.
    pub fn state(&self, i: usize, out: &mut [f64]) {
        assert!(i < self.n_plants, "plant {i} of {}", self.n_plants);
        let n = out.len().min(self.kernel_states);
        self.groups.get_state(i, &mut out[..n]);
    }

    /// Sets the first `min(x.len(), kernel_states)` entries of plant `i`'s
    /// state from `x`.
    ///
    /// # Panics
    /// If `i` is out of range.
    pub fn set_state(&mut self, i: usize, x: &[f64]) {
        assert!(i < self.n_plants, "plant {i} of {}", self.n_plants);
        let n = x.len().min(self.kernel_states);
        self.groups.set_state(i, &x[..n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::testing::random_model;

    /// Every output and state bit of the batch equals the one-by-one step
    /// over a long random run, for several sizes, plant counts that leave
    /// partial chunks, and random switches to the float variant.
    #[test]
    fn batched_step_equals_the_one_by_one_step_bit_for_bit() {
        let mut rng = Rng::seed_from(42);
        for (n_states, n_plants) in [(3, 1), (4, 5), (6, 16), (8, 7), (11, 3), (12, 9)] {
            // Mixed models: every plant its own random matrices; 3 and 4
            // states share a kernel and are batched together.
            let specs: Vec<_> = (0..n_plants)
                .map(|i| {
                    let n = if n_states == 4 && i % 2 == 1 {
                        3
                    } else {
                        n_states
                    };
                    random_model(n, 1e-3, (n_states * 100 + i) as u64)
                })
                .collect();
            let mut alone: Vec<Plant> = specs.iter().map(|s| Plant::new(s).unwrap()).collect();
            for (i, p) in alone.iter_mut().enumerate() {
                p.set_delta(0.01 * i as f64, -0.02);
            }
            let mut batch = PlantBatch::new(&alone).unwrap();
            // The portable kernel too, where the CPU would pick AVX.
            let mut portable = batch.clone();
            portable.groups.set_avx(false);
            let mut y_portable = vec![[0.0; 3]; n_plants];
            let mut u = vec![[0.0; 2]; n_plants];
            let mut float = vec![false; n_plants];
            let mut y = vec![[0.0; 3]; n_plants];
            let mut x = vec![0.0; 12];
            for k in 0..20_000 {
                for i in 0..n_plants {
                    u[i] = [2.0 * rng.uniform() - 1.0, rng.gaussian()];
                    if rng.uniform() < 0.01 {
                        float[i] = !float[i];
                    }
                }
                batch.step(&u, &float, &mut y);
                portable.step(&u, &float, &mut y_portable);
                assert_eq!(y, y_portable, "avx and portable kernels, tick {k}");
                for (i, p) in alone.iter_mut().enumerate() {
                    let want = p.step(float[i], u[i]);
                    assert_eq!(
                        want.map(f64::to_bits),
                        y[i].map(f64::to_bits),
                        "n = {n_states}, plant {i}, tick {k}"
                    );
                    batch.state(i, &mut x);
                    let n = p.n_states();
                    assert_eq!(
                        &x[..n],
                        p.state(),
                        "state, n = {n_states}, plant {i}, tick {k}"
                    );
                }
            }
            // Writing a state lands in the right lane only.
            let last = n_plants - 1;
            batch.set_state(last, &vec![0.5; alone[last].n_states()]);
            alone[last].state_mut().fill(0.5);
            batch.step(&u, &float, &mut y);
            for (i, p) in alone.iter_mut().enumerate() {
                assert_eq!(p.step(float[i], u[i]), y[i]);
            }
        }
    }

    #[test]
    fn mixed_kernel_sizes_and_flat_plants_are_refused() {
        let p = |n, s| Plant::new(&random_model(n, 1e-3, s)).unwrap();
        assert_eq!(
            PlantBatch::new(&[p(4, 1), p(6, 2)]).unwrap_err(),
            PlantBatchError::SizeMismatch {
                index: 1,
                got: 6,
                expected: 4
            }
        );
        assert!(matches!(
            PlantBatch::new(&[p(14, 1)]),
            Err(PlantBatchError::NotFixedSize {
                index: 0,
                n_states: 14
            })
        ));
        assert_eq!(PlantBatch::new(&[]).unwrap_err(), PlantBatchError::Empty);
    }
}
