//! Pictures of actemu's models and runs, as SVG or PNG: a [`Figure`] is a
//! column of [`Panel`]s sharing one x axis, each with line or marker
//! [`Series`], shaded x-intervals ([`Band`]: the status flags of a run),
//! annotated vertical and horizontal lines ([`Marker`]: a bandwidth, the
//! −3 dB level) and lines of notes under the panels (margins, step
//! metrics). It draws what it is given and computes nothing of a model:
//! the binary's `actemu plot` builds the figures from `actemu-lti`'s
//! analysis and the logs. This crate owns the `plotters` dependency; text
//! is drawn with a font it embeds (a DejaVu Sans subset), so no system font
//! library is needed.
//!
//! # Overview
//! - [`Figure`], [`Panel`], [`Series`], [`Band`], [`Marker`]: what to draw.
//! - [`render`]: to a `.svg` or `.png` file; [`render_svg`]: to a string.
//!
//! # Example
//! ```
//! use actemu_plot::{Figure, Panel, Series};
//! let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.01).collect();
//! let fig = Figure::new("a lag", "t (s)").panel(
//!     Panel::new("δ (rad)").series(Series::line("δ", t.iter().map(|&t| (t, 1.0 - (-t / 0.1f64).exp())))),
//! );
//! let svg = actemu_plot::render_svg(&fig)?;
//! assert!(svg.contains("δ (rad)"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod draw;
mod figure;

pub use crate::draw::{PlotError, render, render_png, render_svg};
pub use crate::figure::{Band, Corner, Figure, Marker, Panel, Scale, Series, Style};
