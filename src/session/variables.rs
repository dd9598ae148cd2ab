//! The variables of a simulation, FMI style: a name, a stable value reference, a causality, a unit,
//! start value and range. Value references are assigned in a fixed order (the engine outputs, then
//! the scene's `[[variable]]` entries in file order), so the same scene always gives the same
//! references, also after Export/Import.

use std::collections::HashMap;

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
        }
    }

    fn description(self) -> &'static str {
        match self {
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
            .map(|(&o, name)| Variable {
                name: (*name).to_string(),
                value_reference: 0,
                causality: Causality::Output,
                unit: o.unit().to_string(),
                start: 0.0,
                min: Real::NEG_INFINITY,
                max: Real::INFINITY,
                description: o.description().to_string(),
                tunable: false,
                binding: Binding::Output(o),
            })
            .collect();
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
                binding: Binding::Declared(d.target),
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
