//! The client side: flight software, a vehicle simulation or a test sends
//! commands and load torques to a running rig and reads its state stream.

use std::time::{Duration, Instant};

use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;

use crate::names::{
    ServiceKind, channels_of, create_node, is_valid_channel_count, is_valid_rig_name, monotonic_ns,
    to_service_name,
};
use crate::payload::{Command, LoadTorque, MAX_CHANNELS, State, channel_mask};

/// Why [`ShmClient::open`] failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ClientOpenError {
    /// The rig name cannot be part of a service name.
    #[error("rig name {rig:?} is invalid: use 1 to 64 characters of A-Z a-z 0-9 _ - .")]
    InvalidRigName {
        /// The name given.
        rig: String,
    },
    /// The channel count is 0 or above [`MAX_CHANNELS`].
    #[error("channel count {n_channels} is out of range (1..={MAX_CHANNELS})")]
    InvalidChannelCount {
        /// The count given.
        n_channels: usize,
    },
    /// No emulator has created the rig's services.
    #[error("rig {rig:?} is not running (no service actemu/{rig}/{service})")]
    RigNotRunning {
        /// The rig.
        rig: String,
        /// The first service found missing.
        service: ServiceKind,
    },
    /// The rig runs with another channel count than the client asked for.
    #[error(
        "rig {rig:?} has {} channels, this client was opened for {requested}; refusing to connect",
        rig_channels.map_or_else(|| "an undeclared number of".to_string(), |n| n.to_string())
    )]
    ChannelCountMismatch {
        /// The rig.
        rig: String,
        /// The rig's channel count (from the service attribute).
        rig_channels: Option<usize>,
        /// The client's.
        requested: usize,
    },
    /// iceoryx2 could not create the node.
    #[error("cannot create the iceoryx2 node ({0:?})")]
    Node(NodeCreationFailure),
    /// iceoryx2 could not open a service (e.g. `IncompatibleTypes`: the
    /// payload layout version differs from the rig's).
    #[error("rig {rig:?}: cannot open service actemu/{rig}/{service} ({source:?})")]
    Service {
        /// The rig.
        rig: String,
        /// The service.
        service: ServiceKind,
        /// The iceoryx2 failure.
        source: PublishSubscribeOpenError,
    },
    /// iceoryx2 could not create a publisher (e.g. the rig's publisher limit
    /// is reached).
    #[error("rig {rig:?}: cannot create the {service} publisher ({source:?})")]
    Publisher {
        /// The rig.
        rig: String,
        /// The service.
        service: ServiceKind,
        /// The iceoryx2 failure.
        source: PublisherCreateError,
    },
    /// iceoryx2 could not create the state subscriber (e.g. the rig's
    /// subscriber limit is reached).
    #[error("rig {rig:?}: cannot create the state subscriber ({source:?})")]
    Subscriber {
        /// The rig.
        rig: String,
        /// The iceoryx2 failure.
        source: SubscriberCreateError,
    },
}

/// Why a send failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ClientSendError {
    /// `values.len()` is not the client's channel count.
    #[error("got {got} values, the rig has {expected} channels")]
    ChannelCountMismatch {
        /// The channel count.
        expected: usize,
        /// `values.len()`.
        got: usize,
    },
    /// The mask names a channel at or above the channel count.
    #[error("valid mask {mask:#x} names a channel at or above {n_channels}")]
    MaskOutOfRange {
        /// The mask given.
        mask: u64,
        /// The channel count.
        n_channels: usize,
    },
    /// No sample could be loaned.
    #[error("cannot loan a sample ({0:?})")]
    Loan(LoanError),
    /// The sample could not be delivered.
    #[error("cannot send the sample ({0:?})")]
    Send(SendError),
}

/// What a send put on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sent {
    /// The sequence number (per client and service, from 1).
    pub seq: u64,
    /// The CLOCK_MONOTONIC stamp written into the message, ns.
    pub t_ns: u64,
    /// Subscribers reached (0: the rig is not subscribed, e.g. stopped).
    pub subscribers: usize,
}

/// A client of one rig: publishes [`Command`] and [`LoadTorque`],
/// subscribes to [`State`]. Not `Send` (iceoryx2 `ipc` ports).
pub struct ShmClient {
    command_pub: Publisher<ipc::Service, Command, ()>,
    load_pub: Publisher<ipc::Service, LoadTorque, ()>,
    state_sub: Subscriber<ipc::Service, State, ()>,
    _node: Node<ipc::Service>,
    rig: String,
    n_channels: usize,
    command_seq: u64,
    load_seq: u64,
}

impl core::fmt::Debug for ShmClient {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ShmClient")
            .field("rig", &self.rig)
            .field("n_channels", &self.n_channels)
            .finish_non_exhaustive()
    }
}

impl ShmClient {
    /// Connects to the running rig `rig`, which must have `n_channels`
    /// channels. Only opens (never creates) the services, with no QoS of its
    /// own, so the emulator's [`ShmLimits`](crate::ShmLimits) rule.
    pub fn open(rig: &str, n_channels: usize) -> Result<ShmClient, ClientOpenError> {
        if !is_valid_rig_name(rig) {
            return Err(ClientOpenError::InvalidRigName { rig: rig.into() });
        }
        if !is_valid_channel_count(n_channels) {
            return Err(ClientOpenError::InvalidChannelCount { n_channels });
        }
        let rig_s = rig.to_string();
        let node = create_node(&format!("actemu-client-{rig}")).map_err(ClientOpenError::Node)?;
        let invalid = || ClientOpenError::InvalidRigName { rig: rig_s.clone() };
        let open_err = |service, source| match source {
            PublishSubscribeOpenError::DoesNotExist => ClientOpenError::RigNotRunning {
                rig: rig_s.clone(),
                service,
            },
            source => ClientOpenError::Service {
                rig: rig_s.clone(),
                service,
                source,
            },
        };
        // Open without an attribute requirement and compare the declared
        // count ourselves, so the refusal can say what the rig has.
        let check = |attrs| match channels_of(attrs) {
            Some(n) if n == n_channels => Ok(()),
            found => Err(ClientOpenError::ChannelCountMismatch {
                rig: rig_s.clone(),
                rig_channels: found,
                requested: n_channels,
            }),
        };

        let state_service = node
            .service_builder(&to_service_name(rig, ServiceKind::State).ok_or_else(invalid)?)
            .publish_subscribe::<State>()
            .open()
            .map_err(|e| open_err(ServiceKind::State, e))?;
        check(state_service.attributes())?;
        let command_service = node
            .service_builder(&to_service_name(rig, ServiceKind::Command).ok_or_else(invalid)?)
            .publish_subscribe::<Command>()
            .open()
            .map_err(|e| open_err(ServiceKind::Command, e))?;
        check(command_service.attributes())?;
        let load_service = node
            .service_builder(&to_service_name(rig, ServiceKind::LoadTorque).ok_or_else(invalid)?)
            .publish_subscribe::<LoadTorque>()
            .open()
            .map_err(|e| open_err(ServiceKind::LoadTorque, e))?;
        check(load_service.attributes())?;

        let pub_err = |service, source| ClientOpenError::Publisher {
            rig: rig_s.clone(),
            service,
            source,
        };
        let command_pub = command_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| pub_err(ServiceKind::Command, e))?;
        let load_pub = load_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| pub_err(ServiceKind::LoadTorque, e))?;
        let state_sub = state_service
            .subscriber_builder()
            .create()
            .map_err(|source| ClientOpenError::Subscriber {
                rig: rig_s.clone(),
                source,
            })?;
        Ok(ShmClient {
            command_pub,
            load_pub,
            state_sub,
            _node: node,
            rig: rig_s,
            n_channels,
            command_seq: 0,
            load_seq: 0,
        })
    }

    /// [`open`](Self::open), retried every 20 ms while the rig is not
    /// running, for at most `timeout`. Any other error is returned at once.
    pub fn open_with_timeout(
        rig: &str,
        n_channels: usize,
        timeout: Duration,
    ) -> Result<ShmClient, ClientOpenError> {
        let start = Instant::now();
        loop {
            match ShmClient::open(rig, n_channels) {
                Err(ClientOpenError::RigNotRunning { .. }) if start.elapsed() < timeout => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                r => return r,
            }
        }
    }

    /// The rig name.
    pub fn rig(&self) -> &str {
        &self.rig
    }

    /// The channel count.
    pub fn n_channels(&self) -> usize {
        self.n_channels
    }

    /// Sends a command for every channel (`values.len()` = channel count).
    pub fn send_command(&mut self, values: &[f64]) -> Result<Sent, ClientSendError> {
        self.send_command_masked(channel_mask(self.n_channels), values)
    }

    /// Sends a command for the channels whose bit is set in `valid_mask`;
    /// the other entries of `values` are ignored by the rig.
    pub fn send_command_masked(
        &mut self,
        valid_mask: u64,
        values: &[f64],
    ) -> Result<Sent, ClientSendError> {
        self.check(valid_mask, values)?;
        self.command_seq += 1;
        let mut m = Command::new(self.n_channels);
        m.seq = self.command_seq;
        m.valid_mask = valid_mask;
        m.values[..values.len()].copy_from_slice(values);
        m.t_ns = monotonic_ns();
        let t_ns = m.t_ns;
        let subscribers = self
            .command_pub
            .loan_uninit()
            .map_err(ClientSendError::Loan)?
            .write_payload(m)
            .send()
            .map_err(ClientSendError::Send)?;
        Ok(Sent {
            seq: m.seq,
            t_ns,
            subscribers,
        })
    }

    /// Sends a load torque for every channel.
    pub fn send_load_torque(&mut self, values: &[f64]) -> Result<Sent, ClientSendError> {
        self.send_load_torque_masked(channel_mask(self.n_channels), values)
    }

    /// Sends a load torque for the channels whose bit is set in
    /// `valid_mask`.
    pub fn send_load_torque_masked(
        &mut self,
        valid_mask: u64,
        values: &[f64],
    ) -> Result<Sent, ClientSendError> {
        self.check(valid_mask, values)?;
        self.load_seq += 1;
        let mut m = LoadTorque::new(self.n_channels);
        m.seq = self.load_seq;
        m.valid_mask = valid_mask;
        m.values[..values.len()].copy_from_slice(values);
        m.t_ns = monotonic_ns();
        let subscribers = self
            .load_pub
            .loan_uninit()
            .map_err(ClientSendError::Loan)?
            .write_payload(m)
            .send()
            .map_err(ClientSendError::Send)?;
        Ok(Sent {
            seq: m.seq,
            t_ns: m.t_ns,
            subscribers,
        })
    }

    /// Sends `m` exactly as given, with none of the checks of
    /// [`send_command_masked`](Self::send_command_masked) and without
    /// numbering it: for tests of the rig's refusals (a wrong `n_channels`
    /// or a mask bit at or above it is dropped whole and counted by the
    /// emulator). Returns the subscribers reached.
    pub fn send_raw_command(&mut self, m: &Command) -> Result<usize, ClientSendError> {
        self.command_pub
            .loan_uninit()
            .map_err(ClientSendError::Loan)?
            .write_payload(*m)
            .send()
            .map_err(ClientSendError::Send)
    }

    /// [`send_raw_command`](Self::send_raw_command) for a load torque.
    pub fn send_raw_load_torque(&mut self, m: &LoadTorque) -> Result<usize, ClientSendError> {
        self.load_pub
            .loan_uninit()
            .map_err(ClientSendError::Loan)?
            .write_payload(*m)
            .send()
            .map_err(ClientSendError::Send)
    }

    fn check(&self, valid_mask: u64, values: &[f64]) -> Result<(), ClientSendError> {
        if values.len() != self.n_channels {
            return Err(ClientSendError::ChannelCountMismatch {
                expected: self.n_channels,
                got: values.len(),
            });
        }
        if valid_mask & !channel_mask(self.n_channels) != 0 {
            return Err(ClientSendError::MaskOutOfRange {
                mask: valid_mask,
                n_channels: self.n_channels,
            });
        }
        Ok(())
    }

    /// Takes the oldest queued state, if any, and hands it to `f` in place
    /// (zero-copy: `f` reads shared memory).
    pub fn receive_state_with<R>(
        &mut self,
        f: impl FnOnce(&State) -> R,
    ) -> Result<Option<R>, ReceiveError> {
        Ok(self.state_sub.receive()?.map(|s| f(s.payload())))
    }

    /// Takes the oldest queued state, if any, as a copy.
    pub fn receive_state(&mut self) -> Result<Option<State>, ReceiveError> {
        self.receive_state_with(|s| *s)
    }
}
