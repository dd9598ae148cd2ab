//! Scene files: serde-typed TOML with unknown fields rejected, semantic checks that name the field,
//! `--set key=value` overrides, and the built-in scenes embedded in the binary.
//!
//! The format is documented field by field in `cases/README.md`; the types below are its schema.

#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod bodies;
pub mod build;
pub mod packing;
pub mod refinement;
pub mod validate;
pub mod vortex;

pub use bodies::{BodyDecl, DofDecl, ShapeDecl};
pub use refinement::RefinementDecl;

use serde::{Deserialize, Serialize};

use crate::math::Real;
use crate::solver::Integrator;
use crate::sph::momentum::TensileControl;

/// A scene: fluid, domain, resolution, initial state, numerics and run length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Scene name.
    pub name: String,
    /// One-line description.
    #[serde(default)]
    pub description: String,
    /// Fluid properties.
    pub fluid: FluidSection,
    /// The computational box.
    pub domain: DomainSection,
    /// Particle spacing.
    pub resolution: ResolutionSection,
    /// Fluid regions filled with particles on the lattice.
    pub region: Vec<Region>,
    /// Initial velocity and pressure.
    #[serde(default)]
    pub initial: InitialFlow,
    /// Numerical switches and constants.
    #[serde(default)]
    pub numerics: NumericsSection,
    /// Run length.
    pub time: TimeSection,
    /// Co-simulation variables the scene declares (`[[variable]]`): inputs the master sets at every
    /// step and parameters it may override at `Init`. The built-in outputs are always there.
    #[serde(default)]
    pub variable: Vec<VariableDecl>,
    /// Solids: walls, obstacles, floating and driven bodies (`[[body]]`, spec §7–9).
    #[serde(default)]
    pub body: Vec<BodyDecl>,
    /// A uniform oncoming stream kept by a relaxation zone (`[stream]`), for flows past bodies.
    pub stream: Option<StreamSection>,
    /// Points where the fluid's pressure and velocity are read (`[[probe]]`): co-simulation
    /// outputs `probe.NAME.QUANTITY` and time series in `validate --json` and `run --probes`.
    #[serde(default)]
    pub probe: Vec<ProbeDecl>,
    /// Boxes of finer particles (`[[refinement]]`, adaptive particle refinement; `refinement`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub refinement: Vec<RefinementDecl>,
    /// The refinement level this scene is laid out at (`Scene::at_level`; 0 for a loaded scene):
    /// its spacing is 2^level times `--resolution`'s.
    #[serde(skip)]
    pub spacing_level: u32,
}

/// What a probe reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProbeQuantity {
    /// Gauge pressure p − p_b, Pa.
    Pressure,
    /// Both velocity components, m/s (outputs `velocity_x` and `velocity_y`).
    Velocity,
}

fn both_quantities() -> Vec<ProbeQuantity> {
    vec![ProbeQuantity::Pressure, ProbeQuantity::Velocity]
}

/// `[[probe]]`: a point where the fluid is read (`solver::probes` for the interpolation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeDecl {
    /// Unique name (letters, digits, `_`).
    pub name: String,
    /// The point (m) at t = 0, in the world.
    pub point: [Real; 2],
    /// A `[[body]]` name: the point is then carried with that body's rigid motion (a probe on its
    /// surface or in the fluid beside it); without it the point is fixed.
    pub body: Option<String>,
    /// What it reads (default both).
    #[serde(default = "both_quantities")]
    pub quantities: Vec<ProbeQuantity>,
}

/// `[stream]`: a periodic channel's free stream U∞, restored in the band x0 ≤ x ≤ x1 after every
/// step (the flow leaving the body's wake is relaxed back to U∞ before it re-enters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamSection {
    /// U∞.
    pub velocity: [Real; 2],
    /// Start of the relaxation band.
    pub x0: Real,
    /// End of the relaxation band.
    pub x1: Real,
    /// Relaxation time τ (s).
    pub relaxation_time: Real,
    /// Start-up ramp (s): the band's target rises as U∞ (1 − cos(π t/T))/2 over 0 ≤ t ≤ T, so a
    /// fluid started at rest is brought up to speed without a water-hammer pulse ρ c0 U on the
    /// body (0: U∞ from the start).
    #[serde(default)]
    pub ramp_time: Real,
}

/// The causality a scene may declare (outputs are the engine's, not declared).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeclaredCausality {
    /// Fixed at `Init` (overridable there); changeable between steps only if `tunable`.
    Parameter,
    /// Set by the master at each step; holds until changed.
    Input,
}

/// What a declared variable drives in the engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VariableTarget {
    /// `fluid.viscosity`, ν (m²/s); a parameter.
    Viscosity,
    /// `fluid.sound_speed`, c0 (m/s); a parameter.
    SoundSpeed,
    /// `fluid.max_density_deviation`, the density guard (1); a parameter.
    MaxDensityDeviation,
    /// x component of a uniform body force per unit mass added to gravity (m/s²); an input.
    BodyForceX,
    /// y component of a uniform body force per unit mass added to gravity (m/s²); an input.
    BodyForceY,
    /// The x velocity of the solid named by `body`, whose `motion.x` is `input` (m/s); an input.
    BodyVelocityX,
    /// The y velocity of the solid named by `body`, whose `motion.y` is `input` (m/s); an input.
    BodyVelocityY,
    /// The angular velocity of the solid named by `body`, whose `motion.angle` is `input` (rad/s).
    BodyAngularVelocity,
}

/// The outputs every scene has, in value-reference order (declared names must not repeat them).
pub const ENGINE_OUTPUTS: &[&str] = &[
    "time",
    "kinetic_energy",
    "max_speed",
    "max_density_deviation",
];

impl VariableTarget {
    /// The physically meaningful range of the quantity (ν ≥ 0; c0 and the guard > 0).
    pub fn physical_range(self) -> (Real, Real) {
        match self {
            Self::Viscosity => (0.0, Real::INFINITY),
            Self::SoundSpeed | Self::MaxDensityDeviation => (Real::MIN_POSITIVE, Real::INFINITY),
            Self::BodyForceX
            | Self::BodyForceY
            | Self::BodyVelocityX
            | Self::BodyVelocityY
            | Self::BodyAngularVelocity => (Real::NEG_INFINITY, Real::INFINITY),
        }
    }

    /// The SI unit of the quantity.
    pub fn unit(self) -> &'static str {
        match self {
            Self::Viscosity => "m2/s",
            Self::SoundSpeed => "m/s",
            Self::MaxDensityDeviation => "1",
            Self::BodyForceX | Self::BodyForceY => "m/s2",
            Self::BodyVelocityX | Self::BodyVelocityY => "m/s",
            Self::BodyAngularVelocity => "rad/s",
        }
    }

    /// The causality the target takes.
    pub fn causality(self) -> DeclaredCausality {
        match self {
            Self::Viscosity | Self::SoundSpeed | Self::MaxDensityDeviation => {
                DeclaredCausality::Parameter
            }
            Self::BodyForceX
            | Self::BodyForceY
            | Self::BodyVelocityX
            | Self::BodyVelocityY
            | Self::BodyAngularVelocity => DeclaredCausality::Input,
        }
    }

    /// The scene's own value of a parameter target (`None` for inputs, which start at `start`).
    pub fn scene_value(self, scene: &Scene) -> Option<Real> {
        match self {
            Self::Viscosity => Some(scene.fluid.viscosity),
            Self::SoundSpeed => Some(scene.fluid.sound_speed),
            Self::MaxDensityDeviation => Some(scene.fluid.max_density_deviation),
            _ => None,
        }
    }

    /// Writes a parameter value into the scene before it is built (no effect for inputs).
    pub fn apply_to_scene(self, scene: &mut Scene, value: Real) {
        match self {
            Self::Viscosity => scene.fluid.viscosity = value,
            Self::SoundSpeed => scene.fluid.sound_speed = value,
            Self::MaxDensityDeviation => scene.fluid.max_density_deviation = value,
            _ => {}
        }
    }
}

/// `[[variable]]`: one declared co-simulation variable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariableDecl {
    /// Unique name (letters, digits, `_`, `.`), e.g. `nu` or `force_x`.
    pub name: String,
    /// `parameter` or `input`; must match the target's causality.
    pub causality: DeclaredCausality,
    /// What it drives.
    pub target: VariableTarget,
    /// Inputs: the value at `Init` (default 0). Parameters take the scene's value of the target.
    pub start: Option<Real>,
    /// Smallest accepted value (default: unbounded).
    pub min: Option<Real>,
    /// Largest accepted value (default: unbounded).
    pub max: Option<Real>,
    /// Parameters only: whether `SetVariables` may change it between steps.
    #[serde(default)]
    pub tunable: bool,
    /// Human-readable description.
    #[serde(default)]
    pub description: String,
    /// Body targets: the `[[body]]` name.
    pub body: Option<String>,
}

impl VariableTarget {
    /// The DOF (0 = x, 1 = y, 2 = θ) of a body target.
    pub fn body_dof(self) -> Option<usize> {
        match self {
            Self::BodyVelocityX => Some(0),
            Self::BodyVelocityY => Some(1),
            Self::BodyAngularVelocity => Some(2),
            _ => None,
        }
    }
}

impl VariableDecl {
    /// The accepted range: [min, max] as declared, within the target's physical range.
    pub fn range(&self) -> (Real, Real) {
        let (lo, hi) = self.target.physical_range();
        (
            self.min.unwrap_or(lo).max(lo),
            self.max.unwrap_or(hi).min(hi),
        )
    }
}

/// `[fluid]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSection {
    /// Reference density ρ0.
    pub density: Real,
    /// Kinematic viscosity ν (0 for inviscid).
    pub viscosity: Real,
    /// Speed of sound c0.
    pub sound_speed: Real,
    /// Reference velocity U_ref (shifting magnitude, non-dimensional outputs).
    pub reference_velocity: Real,
    /// Gravity vector; the gravity term exists only when it is non-zero.
    #[serde(default)]
    pub gravity: [Real; 2],
    /// Background pressure p_b of the equation of state.
    #[serde(default)]
    pub background_pressure: Real,
    /// Largest allowed |ρ/ρ0 − 1| before a step is rejected.
    #[serde(default = "default_max_density_deviation")]
    pub max_density_deviation: Real,
}

fn default_max_density_deviation() -> Real {
    0.1
}

/// `[domain]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSection {
    /// Lower corner.
    pub min: [Real; 2],
    /// Upper corner.
    pub max: [Real; 2],
    /// Periodic axes (x, y); a particle leaving the box on a closed axis stops the run.
    #[serde(default)]
    pub periodic: [bool; 2],
}

/// `[resolution]`: Δx = reference_length / particles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResolutionSection {
    /// The length that `particles` spans (the box for TGV, the diameter for the drop).
    pub reference_length: Real,
    /// Particles across the reference length (`--resolution`).
    pub particles: u32,
    /// A point the particle lattice is aligned with: lattice points are at origin + (k + ½)Δx
    /// (default: the domain's lower corner). Put it on a wall so that walls fall between lattice
    /// rows at any resolution.
    pub origin: Option<[Real; 2]>,
}

/// `[[region]]`: a shape filled with fluid particles on the lattice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum Region {
    /// An axis-aligned rectangle.
    Rectangle {
        /// Lower corner.
        min: [Real; 2],
        /// Upper corner.
        max: [Real; 2],
    },
    /// A disc.
    Circle {
        /// Centre.
        center: [Real; 2],
        /// Radius.
        radius: Real,
    },
}

/// `[initial]`: the initial velocity and pressure fields.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "flow", rename_all = "snake_case", deny_unknown_fields)]
pub enum InitialFlow {
    /// Fluid at rest, p = 0.
    #[default]
    Rest,
    /// Taylor–Green vortex on the (square) domain, amplitude U_ref (spec §12):
    /// u = −U cos(2πx/L) sin(2πy/L), v = U sin(2πx/L) cos(2πy/L), p = −(ρ0U²/4)(cos 4πx/L + cos 4πy/L).
    TaylorGreen,
    /// A uniform velocity everywhere (a free stream at t = 0), p = 0.
    Uniform {
        /// The velocity.
        velocity: [Real; 2],
    },
    /// Monaghan's elliptical drop (spec §12): u = −A0 x, v = A0 y about the centre of the first
    /// (circular) region, p = ρ0 A0²/2 (R² − r²).
    EllipticalDrop {
        /// A0 in 1/s.
        strain_rate: Real,
    },
    /// A Taylor vortex carried by a uniform stream (`scene::vortex`, an exact Navier–Stokes
    /// solution): u = U + ω_c r/2 · exp(−r²/(2s₀²)) e_θ, p = −ρ0 ω_c² s₀²/8 · exp(−r²/s₀²) about
    /// `center`, r the minimum-image distance in the periodic box.
    TaylorVortex {
        /// c₀, the vortex's centre.
        center: [Real; 2],
        /// s₀, its core radius (ω changes sign at √2 s₀).
        core_radius: Real,
        /// ω_c, the vorticity at its centre.
        peak_vorticity: Real,
        /// U, the uniform stream that carries it.
        stream: [Real; 2],
    },
}

/// `[numerics]`: every switch of the pipeline, with the spec's defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NumericsSection {
    /// Time integrator.
    pub integrator: Integrator,
    /// Acoustic CFL number (default: the integrator's own, 1.0 for RK4).
    pub cfl: Option<Real>,
    /// δ of the density diffusion term (0 turns it off).
    pub delta: Real,
    /// Renormalised density-gradient correction in ψ_ij (δ+-SPH).
    pub density_gradient_correction: bool,
    /// `[λ_lo, λ_hi]`: renormalise the δ-term's density gradient only where λ_i ≥ λ_hi, not at all
    /// where λ_i ≤ λ_lo, blended between (`sph::renormalisation::density_gradient_matrix`; a
    /// choice beyond spec §3 for thin sheets and jets, docs/stability.md). Default: none, the
    /// spec's correction everywhere.
    pub density_gradient_lambda: Option<[Real; 2]>,
    /// Divide the acoustic limit of the time step by √Λ_max, Λ_max ≥ 1 the largest eigenvalue of
    /// any L_i⁻¹ at the step's start (a choice beyond spec §11, off by default; RK4 only: with
    /// leapfrog, which evaluates its rates at the half step, it has no effect). Where
    /// particles crowd closer than their volumes say, the SPH sums over-count the support and the
    /// pressure–density coupling is stiffer than CFL h/c0 assumes (docs/stability.md, "A crowded
    /// patch and the time step").
    pub crowding_time_step: bool,
    /// Artificial viscosity α of the δ-SPH momentum equation (Antuono et al. 2010): the viscous
    /// term takes ν + α h c0 / 8 (`sph::FluidParams::viscous_nu`). Default 0: the spec's laminar
    /// viscosity alone (no built-in scene sets it; docs/stability.md, "The dam break at any
    /// resolution", gives what it did there).
    pub artificial_viscosity: Real,
    /// Tensile-instability control.
    pub tic: bool,
    /// Its form (with `tic`): `surface_switch` (spec §4, Sun et al. 2018) or `positive_part`
    /// (F_ij = p_j + max(p_i, 0); `sph::momentum::TensileControl`). Default: `positive_part` with a
    /// free surface, `surface_switch` without.
    pub tensile_control: Option<TensileControl>,
    /// Particle shifting.
    pub shifting: bool,
    /// Strength C of the shifting law (1 = the spec's m_j/(ρ_i+ρ_j) weighting, 2 = volume weighting;
    /// default 3, see `sph::shifting`).
    pub shifting_coefficient: Real,
    /// R of the shifting anti-clustering term.
    pub shifting_r: Real,
    /// Exponent n of the shifting anti-clustering term.
    pub shifting_n: i32,
    /// Safeguard |δr̂| ≤ shifting_limit · Δx.
    pub shifting_limit: Real,
    /// U_max of the shifting magnitude (default: the fluid's reference velocity).
    pub shifting_velocity: Option<Real>,
    /// Use the current maximum particle speed as the shifting U_max (instead of a fixed value).
    pub shifting_use_max_speed: bool,
    /// Whether the fluid has a free surface (default: true when an axis is not periodic).
    pub free_surface: Option<bool>,
    /// Hold the fluid's total volume Σ m_i/ρ_i at its initial value by rescaling ρ after every
    /// step (default: on for a confined fluid, i.e. solids and no free surface; see
    /// `solver::volume_constraint`).
    pub volume_constraint: Option<bool>,
    /// After every step, raise the density of each free-surface particle to ρ0 where it is below
    /// (p ≥ p_b there; `solver::surface_density_floor`). Default: on with a free surface.
    pub surface_density_floor: Option<bool>,
    /// Fluid pairs across an undulating solid's midline interact as fluid–ghost pairs
    /// (`sph::visibility`; default on).
    pub midline_stand_ins: bool,
    /// Verlet skin as a fraction of the support radius 2h.
    pub neighbour_skin: Real,
    /// Steps between cell reorderings of the particle arrays.
    pub reorder_interval: u64,
}

impl Default for NumericsSection {
    fn default() -> Self {
        Self {
            integrator: Integrator::Rk4,
            cfl: None,
            delta: 0.1,
            density_gradient_correction: true,
            density_gradient_lambda: None,
            crowding_time_step: false,
            artificial_viscosity: 0.0,
            tic: true,
            tensile_control: None,
            shifting: true,
            shifting_coefficient: 3.0,
            shifting_r: 0.2,
            shifting_n: 4,
            shifting_limit: 0.05,
            shifting_velocity: None,
            shifting_use_max_speed: false,
            free_surface: None,
            volume_constraint: None,
            surface_density_floor: None,
            midline_stand_ins: true,
            neighbour_skin: 0.1,
            reorder_interval: 20,
        }
    }
}

/// `[time]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSection {
    /// End time of `run` (`--until`).
    pub end: Real,
    /// Time between the samples of the probes' time series (`validate --json`, `run --probes`),
    /// s; default `end`/1000. A sample is taken at the first step that reaches each multiple.
    pub probe_interval: Option<Real>,
}

impl TimeSection {
    /// The probes' sampling interval.
    pub fn probe_interval(&self) -> Real {
        self.probe_interval.unwrap_or(self.end / 1000.0)
    }
}

/// A scene error: the field it concerns and why.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum SceneError {
    /// The TOML did not parse or did not match the schema (unknown field, wrong type, missing field).
    #[error("scene is not valid TOML for the schema: {0}")]
    Syntax(String),
    /// A field has a value outside its allowed range.
    #[error("{field}: {reason}")]
    Invalid {
        /// Dotted path of the field.
        field: String,
        /// What is wrong with its value.
        reason: String,
    },
    /// A `--set` override could not be applied.
    #[error("override `{0}`: {1}")]
    Override(String, String),
    /// No built-in scene of that name.
    #[error("no built-in scene named `{0}` (built-in: {1})")]
    UnknownScene(String, String),
}

/// A built-in scene: name, and its TOML source (the same file as in `cases/`).
#[derive(Debug, Clone, Copy)]
pub struct BuiltinScene {
    /// Name, as used by `run NAME`.
    pub name: &'static str,
    /// The TOML text.
    pub source: &'static str,
}

impl BuiltinScene {
    /// The scene's one-line description (empty if the embedded file does not parse, which the
    /// `every_builtin_scene_parses` test rules out).
    pub fn description(&self) -> String {
        Scene::from_toml(self.source)
            .map(|sc| sc.description)
            .unwrap_or_default()
    }
}

/// The scenes embedded in the binary.
pub const BUILTIN_SCENES: &[BuiltinScene] = &[
    BuiltinScene {
        name: "taylor_green",
        source: include_str!("../../cases/taylor_green.toml"),
    },
    BuiltinScene {
        name: "elliptical_drop",
        source: include_str!("../../cases/elliptical_drop.toml"),
    },
    BuiltinScene {
        name: "hydrostatic",
        source: include_str!("../../cases/hydrostatic.toml"),
    },
    BuiltinScene {
        name: "dam_break",
        source: include_str!("../../cases/dam_break.toml"),
    },
    BuiltinScene {
        name: "dam_break_cl",
        source: include_str!("../../cases/dam_break_cl.toml"),
    },
    BuiltinScene {
        name: "cavity",
        source: include_str!("../../cases/cavity.toml"),
    },
    BuiltinScene {
        name: "floating_body",
        source: include_str!("../../cases/floating_body.toml"),
    },
    BuiltinScene {
        name: "cylinder_re100",
        source: include_str!("../../cases/cylinder_re100.toml"),
    },
    BuiltinScene {
        name: "cylinder_re100_unbounded",
        source: include_str!("../../cases/cylinder_re100_unbounded.toml"),
    },
    BuiltinScene {
        name: "fish_control",
        source: include_str!("../../cases/fish_control.toml"),
    },
    BuiltinScene {
        name: "fish_free",
        source: include_str!("../../cases/fish_free.toml"),
    },
    BuiltinScene {
        name: "fish_tethered",
        source: include_str!("../../cases/fish_tethered.toml"),
    },
    BuiltinScene {
        name: "fish_surface",
        source: include_str!("../../cases/fish_surface.toml"),
    },
    BuiltinScene {
        name: "school_pair",
        source: include_str!("../../cases/school_pair.toml"),
    },
    BuiltinScene {
        name: "vortex_advection",
        source: include_str!("../../cases/vortex_advection.toml"),
    },
];

/// The TOML source of a built-in scene.
pub fn builtin_source(name: &str) -> Result<&'static str, SceneError> {
    BUILTIN_SCENES
        .iter()
        .find(|s| s.name == name)
        .map(|s| s.source)
        .ok_or_else(|| {
            let names: Vec<&str> = BUILTIN_SCENES.iter().map(|s| s.name).collect();
            SceneError::UnknownScene(name.to_string(), names.join(", "))
        })
}

/// Applies `key=value` overrides (dotted keys, TOML values; a bare word is a string) to a scene's TOML.
pub fn apply_overrides(source: &str, overrides: &[String]) -> Result<String, SceneError> {
    if overrides.is_empty() {
        return Ok(source.to_string());
    }
    let mut doc: toml::Table = source
        .parse()
        .map_err(|e: toml::de::Error| SceneError::Syntax(e.to_string()))?;
    for item in overrides {
        let (key, raw) = item
            .split_once('=')
            .ok_or_else(|| SceneError::Override(item.clone(), "expected key=value".into()))?;
        let key = key.trim();
        let raw = raw.trim();
        let value = match format!("v = {raw}").parse::<toml::Table>() {
            Ok(mut t) => t
                .remove("v")
                .unwrap_or(toml::Value::String(raw.to_string())),
            Err(_) => toml::Value::String(raw.to_string()),
        };
        let parts: Vec<&str> = key.split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(SceneError::Override(
                item.clone(),
                "empty key segment".into(),
            ));
        }
        let mut table = &mut doc;
        let mut i = 0;
        while i + 1 < parts.len() {
            let part = parts[i];
            i += 1;
            let entry = table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = match entry {
                toml::Value::Table(t) => t,
                toml::Value::Array(a) => {
                    // `body.leader.position=…` or `body.1.position=…` address one [[body]] entry
                    // by its name or its index; `region.radius=…` the last [[region]] entry.
                    let chosen = match parts.get(i).filter(|_| i + 1 < parts.len()) {
                        Some(sel) => array_entry(a, sel),
                        None => None,
                    };
                    let index = match (chosen, parts.get(i).map(|p| p.parse::<usize>())) {
                        (Some(k), _) => {
                            i += 1;
                            k
                        }
                        (None, Some(Ok(k))) if i + 1 < parts.len() => {
                            return Err(SceneError::Override(
                                item.clone(),
                                format!(
                                    "`{part}` has {} entries, so there is no entry {k}",
                                    a.len()
                                ),
                            ))
                        }
                        (None, _) => a.len().saturating_sub(1),
                    };
                    match a.get_mut(index) {
                        Some(toml::Value::Table(t)) => t,
                        _ => {
                            return Err(SceneError::Override(
                                item.clone(),
                                format!("`{part}` is not a table"),
                            ))
                        }
                    }
                }
                _ => {
                    return Err(SceneError::Override(
                        item.clone(),
                        format!("`{part}` is not a table"),
                    ))
                }
            };
        }
        let last = parts[parts.len() - 1];
        table.insert(last.to_string(), value);
    }
    toml::to_string(&doc).map_err(|e| SceneError::Override(overrides.join(" "), e.to_string()))
}

/// The entry of an array of tables that `selector` names: its index (`0`, `1`, …) or the entry
/// whose `name` is `selector`.
fn array_entry(entries: &[toml::Value], selector: &str) -> Option<usize> {
    if let Ok(k) = selector.parse::<usize>() {
        return (k < entries.len()).then_some(k);
    }
    entries
        .iter()
        .position(|e| e.get("name").and_then(toml::Value::as_str) == Some(selector))
}

/// [`apply_overrides`], and where the scene matches the schema but the result does not, an error
/// that names the override to blame ([`blame_override`]) rather than a line of the merged TOML.
pub fn apply_overrides_checked(source: &str, overrides: &[String]) -> Result<String, SceneError> {
    let merged = apply_overrides(source, overrides)?;
    if !overrides.is_empty() && toml::from_str::<Scene>(&merged).is_err() {
        if let Some(e) = blame_override(source, overrides) {
            return Err(e);
        }
    }
    Ok(merged)
}

/// Where the scene itself matches the schema but does not with the overrides, the override to
/// blame, as an [`SceneError::Override`] with the schema's message (not a line of the merged TOML,
/// which the user never wrote): the one after the longest run of overrides that still matched,
/// so that an override another one completes (a new shape, then its size) is not blamed.
fn blame_override(source: &str, overrides: &[String]) -> Option<SceneError> {
    let matches = |n: usize| -> Result<(), toml::de::Error> {
        let merged = apply_overrides(source, &overrides[..n]).map_err(|_| {
            <toml::de::Error as serde::de::Error>::custom("the override does not apply")
        })?;
        toml::from_str::<Scene>(&merged).map(|_| ())
    };
    matches(0).ok()?;
    let last_good = (0..overrides.len()).rev().find(|&n| matches(n).is_ok())?;
    let error = matches(last_good + 1).err()?;
    let item = &overrides[last_good];
    let raw = item.split_once('=').map_or("", |(_, v)| v.trim());
    let hint = if format!("v = {raw}").parse::<toml::Table>().is_err() {
        format!(" (`{raw}` is not a TOML value, so it was read as a string)")
    } else {
        String::new()
    };
    Some(SceneError::Override(
        item.clone(),
        format!("{}{hint}", error.message().trim()),
    ))
}

impl Scene {
    /// Parses and checks a scene.
    pub fn from_toml(source: &str) -> Result<Self, SceneError> {
        let scene: Scene = toml::from_str(source).map_err(|e| SceneError::Syntax(e.to_string()))?;
        scene.validate()?;
        Ok(scene)
    }

    /// Loads a built-in scene by name, or a file by path, with overrides applied.
    pub fn load(name_or_path: &str, overrides: &[String]) -> Result<Self, SceneError> {
        Self::from_toml(&Self::load_source(name_or_path, overrides)?)
    }

    /// The TOML of a built-in scene or a scene file with overrides applied (checked against the
    /// schema as [`Self::load`] does), the text that [`Self::from_toml`] reads.
    pub fn load_source(name_or_path: &str, overrides: &[String]) -> Result<String, SceneError> {
        let source =
            if name_or_path.ends_with(".toml") || std::path::Path::new(name_or_path).is_file() {
                std::fs::read_to_string(name_or_path).map_err(|e| SceneError::Invalid {
                    field: name_or_path.to_string(),
                    reason: format!("cannot read scene file: {e}"),
                })?
            } else {
                builtin_source(name_or_path)?.to_string()
            };
        apply_overrides_checked(&source, overrides)
    }

    /// The lattice anchor: `resolution.origin`, or the domain's lower corner.
    pub fn lattice_origin(&self) -> crate::math::Vector {
        let o = self.resolution.origin.unwrap_or(self.domain.min);
        crate::math::Vector::new(o[0], o[1])
    }

    /// Particle spacing Δx.
    pub fn dx(&self) -> Real {
        let dx = self.resolution.reference_length / self.resolution.particles as Real;
        if self.spacing_level == 0 {
            dx
        } else {
            // A power of two: exact.
            dx * (1u64 << self.spacing_level) as Real
        }
    }

    /// Whether the fluid has a free surface.
    pub fn has_free_surface(&self) -> bool {
        self.numerics
            .free_surface
            .unwrap_or(!(self.domain.periodic[0] && self.domain.periodic[1]))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_scene_parses() {
        for s in BUILTIN_SCENES {
            let scene = Scene::from_toml(s.source).unwrap_or_else(|e| panic!("{}: {e}", s.name));
            assert_eq!(scene.name, s.name);
        }
    }

    /// `[[probe]]` mistakes are refused with the field that is wrong.
    #[test]
    fn probe_errors_name_the_field() {
        let cases: [(&str, &str); 5] = [
            (
                r#"probe=[{ name = "a", point = [1.0, 0.5] }, { name = "a", point = [1.0, 0.2] }]"#,
                "probe[1].name",
            ),
            (
                r#"probe=[{ name = "a b", point = [1.0, 0.5] }]"#,
                "probe[0].name",
            ),
            (
                r#"probe=[{ name = "a", point = [9.0, 0.5] }]"#,
                "probe[0].point",
            ),
            (
                r#"probe=[{ name = "a", point = [1.0, 0.5], body = "lid" }]"#,
                "probe[0].body",
            ),
            (
                r#"probe=[{ name = "a", point = [1.0, 0.5], quantities = [] }]"#,
                "probe[0].quantities",
            ),
        ];
        for (set, field) in cases {
            let e = Scene::load("hydrostatic", &[set.to_string()])
                .unwrap_err()
                .to_string();
            assert!(e.contains(field), "{set}: {e}");
        }
        let e = Scene::load("hydrostatic", &["time.probe_interval=0.0".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("time.probe_interval"), "{e}");
        let ok = Scene::load(
            "hydrostatic",
            &[r#"probe=[{ name = "wall_1", point = [2.0, 0.2], body = "tank" }]"#.into()],
        )
        .unwrap();
        assert_eq!(ok.probe[0].quantities.len(), 2);
    }

    #[test]
    fn unknown_field_is_named() {
        let src =
            apply_overrides(BUILTIN_SCENES[0].source, &["fluid.viscosityy=0.1".into()]).unwrap();
        let e = Scene::from_toml(&src).unwrap_err().to_string();
        assert!(e.contains("viscosityy"), "{e}");
        assert!(e.contains("unknown field"), "{e}");
    }

    /// `numerics.artificial_viscosity` = α adds α h c0 / 8 to the viscous term's ν, turns the
    /// viscous pass on without a fluid viscosity, and is refused outside [0, 1].
    #[test]
    fn artificial_viscosity_adds_alpha_h_c0_over_k() {
        let base = Scene::load("dam_break", &["numerics.artificial_viscosity=0.0".into()]).unwrap();
        let s = Scene::load("dam_break", &["numerics.artificial_viscosity=0.02".into()]).unwrap();
        let (f0, f) = (base.fluid_params(), s.fluid_params());
        assert_eq!(f0.viscous_nu(), f0.nu);
        let expected = f.nu + 0.02 * f.h * f.c0 / 8.0;
        assert!((f.viscous_nu() - expected).abs() <= 1e-15 * expected);
        let inviscid = Scene::load(
            "taylor_green",
            &[
                "fluid.viscosity=0.0".into(),
                "numerics.artificial_viscosity=0.05".into(),
            ],
        )
        .unwrap();
        assert!(inviscid.pipeline().terms.viscosity);
        for bad in ["-0.01", "1.5", "nan"] {
            let e = Scene::load(
                "dam_break",
                &[format!("numerics.artificial_viscosity={bad}")],
            )
            .unwrap_err()
            .to_string();
            assert!(e.contains("artificial_viscosity"), "{bad}: {e}");
        }
    }

    #[test]
    fn density_gradient_lambda_reaches_the_pipeline_and_is_checked() {
        let dam = Scene::load("dam_break", &[]).unwrap();
        let b = dam.pipeline().density_gradient_lambda.unwrap();
        assert_eq!((b.plain, b.full), (0.2, 0.4));
        // Off by default, and off without the gradient correction it bounds.
        let tank = Scene::load("hydrostatic", &[]).unwrap();
        assert_eq!(tank.pipeline().density_gradient_lambda, None);
        let plain = Scene::load(
            "dam_break",
            &["numerics.density_gradient_correction=false".into()],
        )
        .unwrap();
        assert_eq!(plain.pipeline().density_gradient_lambda, None);
        for bad in ["[0.5, 0.4]", "[-0.1, 0.4]", "[0.2, 1.5]", "[0.3, 0.3]"] {
            let e = Scene::load(
                "dam_break",
                &[format!("numerics.density_gradient_lambda={bad}")],
            )
            .unwrap_err()
            .to_string();
            assert!(e.contains("density_gradient_lambda"), "{bad}: {e}");
        }
    }

    #[test]
    fn crowding_time_step_is_off_by_default_and_acts_with_rk4_only() {
        for name in [
            "dam_break_cl",
            "hydrostatic",
            "taylor_green",
            "fish_control",
        ] {
            let scene = Scene::load(name, &[]).unwrap();
            assert!(!scene.pipeline().crowding_time_step, "{name}");
        }
        assert!(
            Scene::load("dam_break", &[])
                .unwrap()
                .pipeline()
                .crowding_time_step
        );
        let on = ["numerics.crowding_time_step=true".to_string()];
        assert!(
            Scene::load("hydrostatic", &on)
                .unwrap()
                .pipeline()
                .crowding_time_step
        );
        let leapfrog = Scene::load(
            "dam_break",
            &[on[0].clone(), "numerics.integrator=leapfrog".into()],
        )
        .unwrap();
        assert!(!leapfrog.pipeline().crowding_time_step);
        let e = Scene::load(
            "taylor_green",
            &[
                on[0].clone(),
                "numerics.density_gradient_correction=false".into(),
            ],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("crowding_time_step"), "{e}");
    }

    #[test]
    fn unknown_field_in_tagged_section_is_named() {
        let src = apply_overrides(BUILTIN_SCENES[1].source, &["initial.strain=3".into()]).unwrap();
        let e = Scene::from_toml(&src).unwrap_err().to_string();
        assert!(e.contains("strain"), "{e}");
    }

    #[test]
    fn ill_typed_field_is_named() {
        let src = apply_overrides(
            BUILTIN_SCENES[0].source,
            &["fluid.sound_speed=\"fast\"".into()],
        )
        .unwrap();
        let e = Scene::from_toml(&src).unwrap_err().to_string();
        assert!(e.contains("sound_speed"), "{e}");
        assert!(e.contains("invalid type") || e.contains("expected"), "{e}");
        let src =
            apply_overrides(BUILTIN_SCENES[0].source, &["domain.periodic=[1, 2]".into()]).unwrap();
        let e = Scene::from_toml(&src).unwrap_err().to_string();
        assert!(e.contains("periodic"), "{e}");
    }

    #[test]
    fn taylor_vortex_needs_a_periodic_box_ten_cores_wide() {
        let vortex = builtin_source("vortex_advection").unwrap();
        let s = Scene::from_toml(vortex).unwrap();
        let v = s.taylor_vortex().unwrap();
        // The initial state is the exact solution at t = 0.
        let x = crate::math::Vector::new(0.57, 0.46);
        assert_eq!(s.initial_state(x), v.state(x, 0.0, s.fluid.density));
        // At the centre: the stream, and p = -rho0 w^2 s0^2 / 8 = -400 * 0.01 / 8.
        let (u, p) = s.initial_state(crate::math::Vector::new(0.5, 0.5));
        assert_eq!((u.x, u.y), (1.0, 0.0));
        assert!((p + 0.5).abs() < 1e-12, "{p}");
        for bad in ["initial.peak_vorticity=0.0", "initial.peak_vorticity=400.0"] {
            let src = apply_overrides(vortex, &[bad.into()]).unwrap();
            let e = Scene::from_toml(&src).unwrap_err().to_string();
            assert!(e.contains("initial.peak_vorticity"), "{e}");
        }
        let too_wide = apply_overrides(vortex, &["initial.core_radius=0.11".into()]).unwrap();
        let e = Scene::from_toml(&too_wide).unwrap_err().to_string();
        assert!(
            e.contains("initial.core_radius") && e.contains("tenth"),
            "{e}"
        );
        let open = apply_overrides(vortex, &["domain.periodic=[true, false]".into()]).unwrap();
        let e = Scene::from_toml(&open).unwrap_err().to_string();
        assert!(e.contains("periodic in x and y"), "{e}");
        let nan = apply_overrides(vortex, &["initial.stream=[nan, 0.0]".into()]).unwrap();
        let e = Scene::from_toml(&nan).unwrap_err().to_string();
        assert!(e.contains("initial.stream"), "{e}");
    }

    #[test]
    fn out_of_range_value_names_field_and_reason() {
        let src =
            apply_overrides(BUILTIN_SCENES[0].source, &["fluid.viscosity=-1".into()]).unwrap();
        let e = Scene::from_toml(&src).unwrap_err();
        assert_eq!(
            e,
            SceneError::Invalid {
                field: "fluid.viscosity".into(),
                reason: "must be finite and >= 0 (got -1)".into()
            }
        );
    }

    #[test]
    fn overrides_set_nested_and_region_values() {
        let src = apply_overrides(
            BUILTIN_SCENES[1].source,
            &[
                "resolution.particles=12".into(),
                "region.radius=0.5".into(),
                "numerics.integrator=leapfrog".into(),
            ],
        )
        .unwrap();
        let s = Scene::from_toml(&src).unwrap();
        assert_eq!(s.resolution.particles, 12);
        assert_eq!(s.numerics.integrator, Integrator::Leapfrog);
        assert!(matches!(s.region[0], Region::Circle { radius, .. } if radius == 0.5));
        assert!(apply_overrides(BUILTIN_SCENES[1].source, &["novalue".into()]).is_err());
    }

    #[test]
    fn regions_outside_the_domain_and_huge_scenes_are_rejected() {
        let src = apply_overrides(BUILTIN_SCENES[1].source, &["region.radius=5.0".into()]).unwrap();
        let e = Scene::from_toml(&src).unwrap_err();
        assert!(
            matches!(&e, SceneError::Invalid { field, .. } if field == "region[0]"),
            "{e}"
        );
        assert!(e.to_string().contains("outside the domain"), "{e}");
        let src = apply_overrides(
            BUILTIN_SCENES[0].source,
            &["resolution.particles=90000".into()],
        )
        .unwrap();
        let e = Scene::from_toml(&src).unwrap_err();
        assert!(e.to_string().contains("above the limit"), "{e}");
    }

    #[test]
    fn unknown_builtin_lists_the_known_ones() {
        let e = builtin_source("nope").unwrap_err().to_string();
        assert!(
            e.contains("taylor_green") && e.contains("elliptical_drop"),
            "{e}"
        );
    }
}
