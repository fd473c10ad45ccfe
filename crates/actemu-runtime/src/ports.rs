//! The port registry: one line per transport, and what a run does with the
//! ports of a rig (open them on the executive, read their reports, shut
//! them down).
//!
//! A transport crate implements [`PortConfig`] for its section's config type
//! (and [`actemu_core::PortSpec`] / [`Port`] for what it opens); adding it
//! here is one line in [`REGISTRY`] behind its cargo feature.

use std::marker::PhantomData;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use actemu_core::{
    Executive, InputBus, Port, PortConfig, PortContext, PortReport, PortSpec, ReportsProbe,
    RigInfo, SectionError,
};
use serde::de::{DeserializeOwned, DeserializeSeed, IgnoredAny, MapAccess, Visitor};

/// What a rig opens of one port: its validated spec, or nothing.
pub type Loaded = Result<Option<Box<dyn PortSpec>>, SectionLoadError>;

/// One transport known to the registry.
#[derive(Clone, Copy)]
pub struct PortKind {
    /// Its rig-file section.
    pub section: &'static str,
    load: fn(&str, &RigInfo) -> Loaded,
}

impl std::fmt::Debug for PortKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PortKind")
            .field("section", &self.section)
            .finish()
    }
}

impl PortKind {
    /// The kind of port configured by `C`.
    pub const fn of<C: PortConfig + DeserializeOwned>() -> PortKind {
        PortKind {
            section: C::SECTION,
            load: load::<C>,
        }
    }

    /// Reads this port's section from the rig file `text` and resolves it
    /// for `rig`.
    pub fn load(&self, text: &str, rig: &RigInfo) -> Loaded {
        (self.load)(text, rig)
    }
}

/// The ports of this build, in the order they open.
pub const REGISTRY: &[PortKind] = &[
    #[cfg(feature = "shm")]
    PortKind::of::<actemu_shm::ShmSection>(),
    #[cfg(feature = "ros2")]
    PortKind::of::<actemu_ros2::Ros2Config>(),
    #[cfg(feature = "can")]
    PortKind::of::<actemu_can::CanConfig>(),
    #[cfg(feature = "dronecan")]
    PortKind::of::<actemu_can::DroneCanConfig>(),
    #[cfg(feature = "live")]
    PortKind::of::<actemu_live::LiveConfig>(),
];

/// Every port section actemu knows, with the cargo feature that builds it
/// (so that a build without one says so instead of "unknown section").
pub const KNOWN_SECTIONS: &[(&str, &str)] = &[
    ("shm", "the iceoryx2 shared-memory port"),
    ("ros2", "the ROS 2 port"),
    ("can", "the SocketCAN port"),
    ("dronecan", "the DroneCAN servo node"),
    ("live", "the Foxglove live view"),
];

/// Why a port's section did not load.
#[derive(Debug)]
pub enum SectionLoadError {
    /// Not what the section's type reads (unknown key, wrong type): the
    /// TOML error, with its place in the file.
    Schema(toml::de::Error),
    /// Read, but invalid.
    Invalid(SectionError),
}

/// Deserializes only `section` of the whole document, so that the TOML
/// deserializer keeps the place of every key (a section cut out as a
/// `toml::Value` would lose it).
fn load<C: PortConfig + DeserializeOwned>(text: &str, rig: &RigInfo) -> Loaded {
    let de = toml::de::Deserializer::parse(text).map_err(SectionLoadError::Schema)?;
    let section = OneSection::<C>(C::SECTION, PhantomData)
        .deserialize(de)
        .map_err(SectionLoadError::Schema)?;
    match section {
        None => Ok(C::absent(rig)),
        Some(c) => c.resolve(rig).map_err(SectionLoadError::Invalid),
    }
}

struct OneSection<C>(&'static str, PhantomData<C>);

impl<'de, C: DeserializeOwned> DeserializeSeed<'de> for OneSection<C> {
    type Value = Option<C>;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Option<C>, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de, C: DeserializeOwned> Visitor<'de> for OneSection<C> {
    type Value = Option<C>;
    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "a rig file")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Option<C>, A::Error> {
        let mut found = None;
        while let Some(key) = map.next_key::<String>()? {
            if key == self.0 {
                found = Some(map.next_value::<C>()?);
            } else {
                map.next_value::<IgnoredAny>()?;
            }
        }
        Ok(found)
    }
}

type SharedPort = Arc<Mutex<Box<dyn Port>>>;

/// The opened ports of a run.
#[derive(Default)]
pub struct Ports {
    open: Vec<SharedPort>,
    /// The start-up banner, one line per fact.
    pub banner: Vec<String>,
    /// Who asked the run to stop through a port (`actemu ctl … stop`).
    stop_cause: actemu_core::StopCause,
}

impl std::fmt::Debug for Ports {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ports")
            .field("open", &self.open.len())
            .finish()
    }
}

/// A port that failed to open.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct OpenError {
    /// The port's section.
    pub section: &'static str,
    /// Why.
    pub message: String,
}

impl Ports {
    /// Opens `specs` on `exec` for `rig` (bus: the rig's input bus, stop:
    /// the run's stop flag). On an error the ports opened so far are shut
    /// down.
    pub fn open(
        specs: &[Box<dyn PortSpec>],
        exec: Executive,
        bus: &mut InputBus,
        rig: &RigInfo,
        stop: &Arc<AtomicBool>,
    ) -> Result<(Executive, Ports), OpenError> {
        let mut ports = Ports::default();
        // The probe sees the ports as they open (filled below); it never
        // waits for a port whose report another thread is taking.
        let shared: Arc<Mutex<Vec<SharedPort>>> = Arc::default();
        let seen = shared.clone();
        let probe: ReportsProbe = Arc::new(move || {
            let Ok(open) = seen.try_lock() else {
                return Vec::new();
            };
            open.iter()
                .filter_map(|p| p.try_lock().ok().map(|p| p.report()))
                .collect()
        });
        let mut ctx = PortContext::new(rig, bus, stop.clone(), probe);
        ports.stop_cause = ctx.stop_cause();
        for spec in specs {
            let section = spec.section();
            match spec.open(&mut ctx) {
                Ok(p) => {
                    let p = Arc::new(Mutex::new(p));
                    if let Ok(mut s) = shared.lock() {
                        s.push(p.clone());
                    }
                    ports.open.push(p);
                }
                Err(e) => {
                    ports.shutdown();
                    return Err(OpenError {
                        section,
                        message: e.to_string(),
                    });
                }
            }
        }
        let (exec, banner) = ctx.attach(exec);
        ports.banner = banner;
        if ports.banner.is_empty() {
            ports
                .banner
                .push("transports: none enabled; actuators hold their initial commands".into());
        }
        Ok((exec, ports))
    }

    /// Every port's report now.
    pub fn reports(&self) -> Vec<PortReport> {
        self.open
            .iter()
            .filter_map(|p| p.lock().ok().map(|p| p.report()))
            .collect()
    }

    /// A probe for the status line, callable from another thread: the
    /// ports' short status parts, joined.
    pub fn status_probe(&self) -> impl Fn() -> String + Send + 'static {
        let open = self.open.clone();
        move || {
            open.iter()
                .filter_map(|p| p.lock().ok().map(|p| p.report().status))
                .filter(|s| !s.is_empty())
                .collect::<Vec<_>>()
                .join("  ")
        }
    }

    /// Who asked the run to stop through a port, if one did (otherwise a
    /// raised stop flag was a signal).
    pub fn stop_cause(&self) -> Option<&'static str> {
        self.stop_cause.get()
    }

    /// Why a port failed on the real-time thread before the first tick.
    pub fn open_error(&self) -> Option<String> {
        self.open
            .iter()
            .find_map(|p| p.lock().ok().and_then(|mut p| p.open_error()))
    }

    /// Stops every port (the executive has stopped); their reports then
    /// hold the final counters. Call it outside any port's runtime.
    pub fn shutdown(&mut self) {
        for p in &self.open {
            if let Ok(mut p) = p.lock() {
                p.shutdown();
            }
        }
    }
}
