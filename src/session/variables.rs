//! The variables of a simulation, FMI style: a name, a stable value reference, a causality, a unit,
//! start value and range. Value references are assigned in a fixed order (the engine outputs, then
//! the scene's `[[variable]]` entries in file order), so the same scene always gives the same
//! references, also after Export/Import.

use std::collections::HashMap;

use crate::body::UndulationInput;
use crate::math::Real;
use crate::scene::{DeclaredCausality, Scene, VariableTarget, ENGINE_OUTPUTS};

/// The role of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Fixed at `Init`; changeable between steps only if tunable.
    Parameter,
    /// Set by the master; applies from the start of the next step.
    Input,
    /// Computed by the engine.
    Output,
}

/// An engine output every scene has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngineOutput {
    /// Simulated time, s.
    Time,
    /// Kinetic energy of the fluid, ½ Σ m|u|², J/m.
    KineticEnergy,
    /// max |u| over the fluid, m/s.
    MaxSpeed,
    /// max |ρ/ρ0 − 1| over the fluid.
    MaxDensityDeviation,
    /// A quantity of solid `solid` (scene order): `<name>.<quantity>`.
    Body {
        /// Index of the solid.
        solid: u16,
        /// Which quantity.
        quantity: BodyQuantity,
    },
    /// A reading of probe `probe` (scene order): `probe.<name>.<quantity>`.
    Probe {
        /// Index of the probe.
        probe: u16,
        /// Which reading.
        quantity: ProbeOutput,
    },
}

/// The readings a probe gives (`solver::probes`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProbeOutput {
    /// Gauge pressure p − p_b.
    Pressure,
    /// u_x.
    VelocityX,
    /// u_y.
    VelocityY,
}

impl ProbeOutput {
    /// The variable name's last part.
    pub fn suffix(self) -> &'static str {
        match self {
            Self::Pressure => "pressure",
            Self::VelocityX => "velocity_x",
            Self::VelocityY => "velocity_y",
        }
    }

    /// The value in a reading.
    pub fn of(self, r: &crate::solver::probes::ProbeReading) -> Real {
        match self {
            Self::Pressure => r.pressure,
            Self::VelocityX => r.velocity.x,
            Self::VelocityY => r.velocity.y,
        }
    }
}

/// The outputs every solid has (spec §8, §9; issue 4's interface list).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyQuantity {
    /// x of the centre of mass.
    X,
    /// y of the centre of mass.
    Y,
    /// Angle.
    Angle,
    /// V_x.
    Vx,
    /// V_y.
    Vy,
    /// ω.
    Omega,
    /// F_x on the solid.
    Fx,
    /// F_y on the solid.
    Fy,
    /// Torque about the centre of mass.
    Torque,
    /// Power spent on the fluid.
    Power,
    /// Pressure part of F_x.
    FxPressure,
    /// Pressure part of F_y.
    FyPressure,
    /// Viscous part of F_x.
    FxViscous,
    /// Viscous part of F_y.
    FyViscous,
    /// Pressure part of the torque.
    TorquePressure,
    /// Viscous part of the torque.
    TorqueViscous,
    /// An undulating body's F·e along its heading (thrust minus drag).
    Thrust,
    /// An undulating body's phase φ mod 2π.
    Phase,
    /// An undulating body's Froude efficiency over the last complete period.
    FroudeEfficiency,
    /// An undulating body's pressure thrust along the heading, mean over the last period.
    MeanPressureThrust,
    /// An undulating body's power spent on the fluid, mean over the last period.
    MeanPower,
    /// An undulating body's speed along its heading (relative to the undisturbed fluid), mean over
    /// the last period.
    MeanSpeed,
}

impl BodyQuantity {
    /// Every quantity, in value-reference order.
    pub const ALL: [Self; 16] = [
        Self::X,
        Self::Y,
        Self::Angle,
        Self::Vx,
        Self::Vy,
        Self::Omega,
        Self::Fx,
        Self::Fy,
        Self::Torque,
        Self::Power,
        Self::FxPressure,
        Self::FyPressure,
        Self::FxViscous,
        Self::FyViscous,
        Self::TorquePressure,
        Self::TorqueViscous,
    ];

    /// The extra outputs of an undulating body (issue 5), after [`Self::ALL`].
    pub const SWIMMING: [Self; 6] = [
        Self::Thrust,
        Self::Phase,
        Self::FroudeEfficiency,
        Self::MeanPressureThrust,
        Self::MeanPower,
        Self::MeanSpeed,
    ];

    /// The name suffix after `<body>.`.
    pub fn suffix(self) -> &'static str {
        match self {
            Self::X => "x",
            Self::Y => "y",
            Self::Angle => "angle",
            Self::Vx => "vx",
            Self::Vy => "vy",
            Self::Omega => "omega",
            Self::Fx => "fx",
            Self::Fy => "fy",
            Self::Torque => "torque",
            Self::Power => "power",
            Self::FxPressure => "fx_pressure",
            Self::FyPressure => "fy_pressure",
            Self::FxViscous => "fx_viscous",
            Self::FyViscous => "fy_viscous",
            Self::TorquePressure => "torque_pressure",
            Self::TorqueViscous => "torque_viscous",
            Self::Thrust => "thrust",
            Self::Phase => "phase",
            Self::FroudeEfficiency => "froude_efficiency",
            Self::MeanPressureThrust => "mean_pressure_thrust",
            Self::MeanPower => "mean_power",
            Self::MeanSpeed => "mean_speed",
        }
    }

    fn unit(self) -> &'static str {
        match self {
            Self::X | Self::Y => "m",
            Self::Angle => "rad",
            Self::Vx | Self::Vy => "m/s",
            Self::Omega => "rad/s",
            Self::Torque | Self::TorquePressure | Self::TorqueViscous => "N",
            Self::Power | Self::MeanPower => "W/m",
            Self::Phase => "rad",
            Self::FroudeEfficiency => "1",
            Self::MeanSpeed => "m/s",
            _ => "N/m",
        }
    }

    fn description(self) -> &'static str {
        match self {
            Self::X => "x of the centre of mass",
            Self::Y => "y of the centre of mass",
            Self::Angle => "angle (counter-clockwise)",
            Self::Vx => "x velocity of the centre of mass",
            Self::Vy => "y velocity of the centre of mass",
            Self::Omega => "angular velocity",
            Self::Fx => "x force of the fluid on the solid, per unit depth",
            Self::Fy => "y force of the fluid on the solid, per unit depth",
            Self::Torque => "torque of the fluid about the centre of mass, per unit depth",
            Self::Power => "power the solid spends on the fluid, per unit depth",
            Self::FxPressure => "pressure part of fx",
            Self::FyPressure => "pressure part of fy",
            Self::FxViscous => "viscous part of fx",
            Self::FyViscous => "viscous part of fy",
            Self::TorquePressure => "pressure part of the torque",
            Self::TorqueViscous => "viscous part of the torque",
            Self::Thrust => "fluid force along the heading (tail to head), thrust minus drag, per unit depth",
            Self::Phase => "undulation phase mod 2 pi",
            Self::FroudeEfficiency => {
                "Froude efficiency <pressure thrust><speed>/<power> over the last complete period"
            }
            Self::MeanPressureThrust => "pressure force along the heading, mean over the last period",
            Self::MeanPower => "power spent on the fluid, mean over the last period",
            Self::MeanSpeed => {
                "speed along the heading relative to the undisturbed fluid, mean over the last period"
            }
        }
    }
}

impl EngineOutput {
    const ALL: [Self; 4] = [
        Self::Time,
        Self::KineticEnergy,
        Self::MaxSpeed,
        Self::MaxDensityDeviation,
    ];

    fn unit(self) -> &'static str {
        match self {
            Self::Time => "s",
            Self::KineticEnergy => "J/m",
            Self::MaxSpeed => "m/s",
            Self::MaxDensityDeviation => "1",
            Self::Body { quantity, .. } => quantity.unit(),
            Self::Probe {
                quantity: ProbeOutput::Pressure,
                ..
            } => "Pa",
            Self::Probe { .. } => "m/s",
        }
    }

    fn description(self) -> &'static str {
        match self {
            Self::Body { quantity, .. } => quantity.description(),
            Self::Probe { quantity, .. } => match quantity {
                ProbeOutput::Pressure => {
                    "gauge pressure at the probe (Shepard sum over the fluid within the support, hydrostatically carried to the point)"
                }
                ProbeOutput::VelocityX => "x velocity at the probe (Shepard sum over the fluid within the support)",
                ProbeOutput::VelocityY => "y velocity at the probe (Shepard sum over the fluid within the support)",
            },
            Self::Time => "simulated time",
            Self::KineticEnergy => "kinetic energy of the fluid per unit depth, sum of m |u|^2 / 2",
            Self::MaxSpeed => "largest fluid particle speed",
            Self::MaxDensityDeviation => "largest |rho/rho0 - 1| over the fluid particles",
        }
    }
}

/// Where a variable's value comes from or goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Binding {
    /// Computed by the engine.
    Output(EngineOutput),
    /// Declared by the scene; drives this engine quantity.
    Declared(VariableTarget),
    /// An input of an undulating solid (`<body>.amplitude`, …; spec §10).
    Undulation {
        /// Index of the solid.
        solid: u16,
        /// Which input.
        input: UndulationInput,
    },
    /// Declared by the scene: the rate of an input DOF (0 = x, 1 = y, 2 = θ) of a solid.
    BodyInput {
        /// Index of the solid.
        solid: u16,
        /// The DOF.
        dof: u8,
    },
}

/// One variable of a simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Unique name.
    pub name: String,
    /// Stable handle (index into the table).
    pub value_reference: u32,
    /// Parameter, input or output.
    pub causality: Causality,
    /// SI unit as text.
    pub unit: String,
    /// Value at `Init`, after parameter overrides (outputs: at t = 0).
    pub start: Real,
    /// Smallest accepted value (−∞ for outputs).
    pub min: Real,
    /// Largest accepted value (+∞ for outputs).
    pub max: Real,
    /// Human-readable description.
    pub description: String,
    /// Parameters: changeable between steps.
    pub tunable: bool,
    /// What it is bound to.
    pub binding: Binding,
}

impl Variable {
    /// Whether this is the simulated time, FMI's independent variable.
    pub fn is_time(&self) -> bool {
        matches!(self.binding, Binding::Output(EngineOutput::Time))
    }

    /// An engine output: unbounded, not tunable, its unit from `o`; the value reference is
    /// assigned by the table.
    fn output(name: String, o: EngineOutput, description: String) -> Self {
        Self {
            name,
            value_reference: 0,
            causality: Causality::Output,
            unit: o.unit().to_string(),
            start: 0.0,
            min: Real::NEG_INFINITY,
            max: Real::INFINITY,
            description,
            tunable: false,
            binding: Binding::Output(o),
        }
    }
}

/// All variables of a simulation, in value-reference order.
#[derive(Debug, Clone, PartialEq)]
pub struct VariableTable {
    vars: Vec<Variable>,
    by_name: HashMap<String, u32>,
}

impl VariableTable {
    /// The table of `scene` (already validated), with parameter start values from the scene (which
    /// holds any `Init` overrides). Output start values are filled in by the simulation.
    pub fn for_scene(scene: &Scene) -> Self {
        let mut vars: Vec<Variable> = EngineOutput::ALL
            .iter()
            .zip(ENGINE_OUTPUTS)
            .map(|(&o, name)| Variable::output((*name).to_string(), o, o.description().to_string()))
            .collect();
        for (k, b) in scene.body.iter().enumerate() {
            let swims = b.undulation.is_some();
            let extra = if swims {
                &BodyQuantity::SWIMMING[..]
            } else {
                &[]
            };
            for &q in BodyQuantity::ALL.iter().chain(extra) {
                let o = EngineOutput::Body {
                    solid: k as u16,
                    quantity: q,
                };
                vars.push(Variable::output(
                    format!("{}.{}", b.name, q.suffix()),
                    o,
                    format!("{}: {}", b.name, o.description()),
                ));
            }
        }
        for (k, p) in scene.probe.iter().enumerate() {
            use crate::scene::ProbeQuantity;
            let mut readings = Vec::new();
            if p.quantities.contains(&ProbeQuantity::Pressure) {
                readings.push(ProbeOutput::Pressure);
            }
            if p.quantities.contains(&ProbeQuantity::Velocity) {
                readings.extend([ProbeOutput::VelocityX, ProbeOutput::VelocityY]);
            }
            for quantity in readings {
                let o = EngineOutput::Probe {
                    probe: k as u16,
                    quantity,
                };
                vars.push(Variable::output(
                    format!("probe.{}.{}", p.name, quantity.suffix()),
                    o,
                    format!("probe {}: {}", p.name, o.description()),
                ));
            }
        }
        for (k, b) in scene.body.iter().enumerate() {
            let Some(u) = &b.undulation else { continue };
            let (bounds, initial) = (u.bounds(), u.initial());
            for input in UndulationInput::ALL {
                let (min, max) = bounds[input.index()];
                vars.push(Variable {
                    name: format!("{}.{}", b.name, input.suffix()),
                    value_reference: 0,
                    causality: Causality::Input,
                    unit: input.unit().to_string(),
                    start: initial[input.index()],
                    min,
                    max,
                    description: format!("{}: {}", b.name, input.description()),
                    tunable: false,
                    binding: Binding::Undulation {
                        solid: k as u16,
                        input,
                    },
                });
            }
        }
        for d in &scene.variable {
            let (min, max) = d.range();
            let causality = match d.causality {
                DeclaredCausality::Parameter => Causality::Parameter,
                DeclaredCausality::Input => Causality::Input,
            };
            vars.push(Variable {
                name: d.name.clone(),
                value_reference: 0,
                causality,
                unit: d.target.unit().to_string(),
                start: d
                    .target
                    .scene_value(scene)
                    .unwrap_or(d.start.unwrap_or(0.0)),
                min,
                max,
                description: d.description.clone(),
                tunable: d.tunable,
                binding: match (d.target.body_dof(), &d.body) {
                    (Some(dof), Some(name)) => Binding::BodyInput {
                        solid: scene.body.iter().position(|b| &b.name == name).unwrap_or(0) as u16,
                        dof: dof as u8,
                    },
                    _ => Binding::Declared(d.target),
                },
            });
        }
        let mut by_name = HashMap::new();
        for (k, v) in vars.iter_mut().enumerate() {
            v.value_reference = k as u32;
            by_name.insert(v.name.clone(), k as u32);
        }
        Self { vars, by_name }
    }

    /// The variables, to fill in output start values.
    pub(crate) fn vars_mut(&mut self) -> &mut [Variable] {
        &mut self.vars
    }

    /// All variables.
    pub fn all(&self) -> &[Variable] {
        &self.vars
    }

    /// The variable with this value reference.
    pub fn get(&self, vr: u32) -> Option<&Variable> {
        self.vars.get(vr as usize)
    }

    /// The variable with this name.
    pub fn by_name(&self, name: &str) -> Option<&Variable> {
        self.by_name.get(name).and_then(|&vr| self.get(vr))
    }

    /// Number of variables.
    pub fn len(&self) -> usize {
        self.vars.len()
    }

    /// Whether there are none (never: the engine outputs are always there).
    pub fn is_empty(&self) -> bool {
        self.vars.is_empty()
    }

    /// Checks a value for a variable the master writes: finite and within [min, max]. The message
    /// names the variable, its reference and the value.
    pub fn check_value(&self, var: &Variable, value: Real) -> Result<(), String> {
        if !value.is_finite() {
            return Err(format!(
                "value {value} for `{}` (value reference {}) is not finite",
                var.name, var.value_reference
            ));
        }
        if value < var.min || value > var.max {
            return Err(format!(
                "value {value} for `{}` (value reference {}) is outside [{}, {}]",
                var.name, var.value_reference, var.min, var.max
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn references_follow_outputs_then_declarations() {
        let scene = Scene::load("taylor_green", &[]).unwrap();
        let t = VariableTable::for_scene(&scene);
        for (k, name) in ENGINE_OUTPUTS.iter().enumerate() {
            let v = t.by_name(name).unwrap();
            assert_eq!(v.value_reference, k as u32);
            assert_eq!(v.causality, Causality::Output);
        }
        for (k, d) in scene.variable.iter().enumerate() {
            let v = t.get((ENGINE_OUTPUTS.len() + k) as u32).unwrap();
            assert_eq!(v.name, d.name);
        }
        let nu = t.by_name("nu").unwrap();
        assert_eq!(nu.start, scene.fluid.viscosity);
        assert!(t.check_value(nu, -1.0).is_err());
        assert!(t.check_value(nu, Real::NAN).is_err());
        assert!(t.check_value(nu, 0.02).is_ok());
    }
}
