//! What the interface benchmarks share.

/// The tiny scene of the interface benchmarks: a drop at rest, 6 particles across (32 particles),
/// so that a communication step is almost nothing but the call.
pub fn tiny_source() -> String {
    sph_cosim::scene::apply_overrides(
        sph_cosim::scene::builtin_source("elliptical_drop").unwrap_or_default(),
        &[
            "resolution.particles=6".to_string(),
            "initial.strain_rate=0.0".to_string(),
        ],
    )
    .unwrap_or_default()
}
