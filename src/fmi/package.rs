//! The FMU archive (FMI 3.0 §2.5): a zip with `modelDescription.xml`, the shared library under
//! `binaries/<platform>/<modelIdentifier>.so`, and the scene under `resources/`.

use std::io::Write;
use std::path::{Path, PathBuf};

use zip::write::SimpleFileOptions;

use super::instance::SCENE_RESOURCE;
use super::model_description::{instantiation_token, model_description, model_identifier};
use crate::session::Simulation;

/// The platform tuple of this build's binaries (FMI 3.0 §2.5.1.4).
pub const PLATFORM: &str = "x86_64-linux";

/// Why an FMU could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PackageError {
    /// The scene does not build.
    #[error("scene: {0}")]
    Scene(String),
    /// The shared library is not there.
    #[error(
        "the FMU library {path} is missing ({source}); build it with `cargo build --release -p sph-cosim-fmu` \
         or name it with --library"
    )]
    Library {
        /// Where it was looked for.
        path: PathBuf,
        /// The read error.
        source: std::io::Error,
    },
    /// Writing the archive failed.
    #[error("writing {path}: {reason}")]
    Write {
        /// The FMU file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
}

/// What [`write_fmu`] wrote.
#[derive(Debug, Clone)]
pub struct FmuSummary {
    /// The `modelIdentifier`.
    pub model_identifier: String,
    /// The instantiation token.
    pub token: String,
    /// Variables in `modelDescription.xml`.
    pub variables: usize,
    /// Fluid particles of the scene as built.
    pub particles: usize,
    /// Bytes of the archive.
    pub bytes: u64,
}

/// Writes the FMU of scene TOML `source` (overrides applied) to `out`, with the shared library read
/// from `library`. The scene is built once, to check it and to fill in the output start values and
/// the `DefaultExperiment`'s step.
pub fn write_fmu(source: &str, library: &Path, out: &Path) -> Result<FmuSummary, PackageError> {
    let sim =
        Simulation::new(source, &[], u64::MAX).map_err(|e| PackageError::Scene(e.to_string()))?;
    let token = instantiation_token(source);
    let xml = model_description(&sim, &token).map_err(|e| PackageError::Scene(e.message))?;
    let identifier = model_identifier(&sim.scene().name);
    let binary = std::fs::read(library).map_err(|source| PackageError::Library {
        path: library.to_path_buf(),
        source,
    })?;
    let fail = |reason: String| PackageError::Write {
        path: out.to_path_buf(),
        reason,
    };
    let file = std::fs::File::create(out).map_err(|e| fail(e.to_string()))?;
    let mut zip = zip::ZipWriter::new(file);
    let deflated = SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .unix_permissions(0o644);
    let entries: [(String, &[u8], u32); 3] = [
        ("modelDescription.xml".to_string(), xml.as_bytes(), 0o644),
        (
            format!("binaries/{PLATFORM}/{identifier}.so"),
            &binary,
            0o755,
        ),
        (
            format!("resources/{SCENE_RESOURCE}"),
            source.as_bytes(),
            0o644,
        ),
    ];
    for (name, bytes, mode) in entries {
        zip.start_file(name, deflated.unix_permissions(mode))
            .map_err(|e| fail(e.to_string()))?;
        zip.write_all(bytes).map_err(|e| fail(e.to_string()))?;
    }
    let file = zip.finish().map_err(|e| fail(e.to_string()))?;
    let bytes = file.metadata().map(|m| m.len()).unwrap_or(0);
    Ok(FmuSummary {
        model_identifier: identifier,
        token,
        variables: sim.variables().len(),
        particles: sim.fluid_particles(),
        bytes,
    })
}
