//! The ping side of the latency benchmark: publish a command, busy-poll the
//! state stream until a state echoes that command's sequence number. The
//! same function measures a raw pong (the `actemu-shm-peer pong` echo) and a
//! real emulator at its tick rate.

use std::time::Duration;

use iceoryx2::port::ReceiveError;

use crate::client::{ClientSendError, ShmClient};
use crate::names::monotonic_ns;

/// Percentiles of a set of latencies, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LatencyStats {
    /// Number of samples.
    pub samples: usize,
    /// Smallest.
    pub min_ns: u64,
    /// Median (nearest rank).
    pub p50_ns: u64,
    /// 99th percentile (nearest rank).
    pub p99_ns: u64,
    /// Largest.
    pub max_ns: u64,
}

impl LatencyStats {
    /// The statistics of `samples` (sorted in place); `None` if empty.
    pub fn from_samples(samples: &mut [u64]) -> Option<LatencyStats> {
        if samples.is_empty() {
            return None;
        }
        samples.sort_unstable();
        let n = samples.len();
        // Nearest-rank percentile: the smallest value with at least p % of
        // the samples at or below it.
        let rank = |p: usize| samples[(n * p).div_ceil(100).clamp(1, n) - 1];
        Some(LatencyStats {
            samples: n,
            min_ns: samples[0],
            p50_ns: rank(50),
            p99_ns: rank(99),
            max_ns: samples[n - 1],
        })
    }
}

/// How [`ping`] runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PingOptions {
    /// Measured round trips.
    pub samples: usize,
    /// Round trips before measuring (page faults, connection set-up).
    pub warmup: usize,
    /// The channel whose `last_seq` is watched; the command is sent for
    /// this channel only.
    pub channel: usize,
    /// Give up on one round trip after this long and count a timeout.
    pub timeout: Duration,
    /// Pause between round trips (0 = back to back). A pause lets an
    /// emulator's tick phase vary from sample to sample.
    pub gap: Duration,
}

impl Default for PingOptions {
    fn default() -> Self {
        PingOptions {
            samples: 10_000,
            warmup: 1_000,
            channel: 0,
            timeout: Duration::from_secs(1),
            gap: Duration::ZERO,
        }
    }
}

/// What [`ping`] measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PingReport {
    /// Client publish → client has received a state with that seq.
    pub round_trip: Option<LatencyStats>,
    /// Client publish → the state with that seq was stamped by the
    /// publisher (`State::stamp_ns − Command::t_ns`, one clock).
    pub to_state_publish: Option<LatencyStats>,
    /// Round trips that hit the timeout.
    pub timeouts: usize,
}

/// Why [`ping`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PingError {
    /// The channel is not one of the client's.
    #[error("ping channel {channel} is out of range (the rig has {n_channels})")]
    ChannelOutOfRange {
        /// The channel given.
        channel: usize,
        /// The channel count.
        n_channels: usize,
    },
    /// A command could not be sent.
    #[error(transparent)]
    Send(#[from] ClientSendError),
    /// The state stream failed.
    #[error("state receive failed ({0:?})")]
    Receive(ReceiveError),
}

/// Measures publish → state-containing-that-seq round trips through
/// whatever serves the rig: each round trip sends a command for
/// `opts.channel` and busy-polls (no sleep, no event) until a state has
/// `channels[opts.channel].last_seq ≥ seq`. Run it pinned
/// (`taskset -c 0,1`) and never on the same single core as the server.
pub fn ping(client: &mut ShmClient, opts: &PingOptions) -> Result<PingReport, PingError> {
    let n = client.n_channels();
    if opts.channel >= n {
        return Err(PingError::ChannelOutOfRange {
            channel: opts.channel,
            n_channels: n,
        });
    }
    let mask = 1u64 << opts.channel;
    let mut values = vec![0.0; n];
    let mut rtt = Vec::with_capacity(opts.samples);
    let mut one_way = Vec::with_capacity(opts.samples);
    let mut timeouts = 0;
    // Drop states queued before the first ping.
    while client
        .receive_state()
        .map_err(PingError::Receive)?
        .is_some()
    {}
    let timeout_ns = opts.timeout.as_nanos() as u64;
    for i in 0..opts.warmup + opts.samples {
        values[opts.channel] = (i % 1000) as f64 * 1e-4;
        let sent = client.send_command_masked(mask, &values)?;
        let mut got = None;
        while got.is_none() {
            if let Some(Some(stamp)) = client
                .receive_state_with(|s| {
                    (s.channels[opts.channel].last_seq >= sent.seq).then_some(s.stamp_ns)
                })
                .map_err(PingError::Receive)?
            {
                got = Some((monotonic_ns(), stamp));
            } else if monotonic_ns() - sent.t_ns > timeout_ns {
                break;
            }
        }
        match got {
            Some((t_rx, stamp)) if i >= opts.warmup => {
                rtt.push(t_rx - sent.t_ns);
                one_way.push(stamp.saturating_sub(sent.t_ns));
            }
            Some(_) => {}
            None => timeouts += 1,
        }
        if !opts.gap.is_zero() {
            std::thread::sleep(opts.gap);
        }
    }
    Ok(PingReport {
        round_trip: LatencyStats::from_samples(&mut rtt),
        to_state_publish: LatencyStats::from_samples(&mut one_way),
        timeouts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let mut v: Vec<u64> = (1..=100).rev().collect();
        let s = LatencyStats::from_samples(&mut v).unwrap();
        assert_eq!((s.min_ns, s.p50_ns, s.p99_ns, s.max_ns), (1, 50, 99, 100));
        let mut one = [7];
        let s = LatencyStats::from_samples(&mut one).unwrap();
        assert_eq!((s.p50_ns, s.p99_ns), (7, 7));
        assert!(LatencyStats::from_samples(&mut []).is_none());
    }
}
