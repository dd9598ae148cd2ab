//! Solids (DESIGN layer 2): shapes and, with issue 4, ghost particles, rigid-body dynamics and forces.
//!
//! Only the geometry exists so far ([`shape`]); the solver does not use it yet.

#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod shape;

pub use shape::Shape;
