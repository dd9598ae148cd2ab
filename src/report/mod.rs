//! Validation cases and reports: each case runs a scene, measures its error against the reference
//! and its wall time.

pub mod validation;
pub mod solid_cases;
