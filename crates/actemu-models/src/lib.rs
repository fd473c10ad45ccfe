//! The five Flixan actuator models (Flixan manual, chapter 4).
#![deny(missing_docs)]
