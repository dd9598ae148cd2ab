//! The `modelDescription.xml` of an FMI 3.0 Co-Simulation FMU, generated from a simulation's
//! variables (FMI 3.0 §2.4, §4.3): every variable as `Float64` with its value reference, causality,
//! variability, start, range, unit and description; the units; the `ModelStructure`'s outputs and
//! initial unknowns; a `DefaultExperiment` from the scene.

use quick_xml::events::{BytesDecl, Event};
use quick_xml::Writer;

use super::FmiError;
use crate::math::Real;
use crate::session::{Causality, Simulation, Variable};

/// The FMI version the FMU implements.
pub const FMI_VERSION: &str = "3.0";

/// The log categories the FMU declares, and what each carries.
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    ("logStatusWarning", "calls that return fmi3Warning"),
    (
        "logStatusDiscard",
        "communication steps discarded by a stability guard",
    ),
    ("logStatusError", "calls that return fmi3Error"),
    ("logStatusFatal", "calls that return fmi3Fatal"),
    (
        "logEvents",
        "instantiation, mode changes and completed communication steps",
    ),
];

/// The `modelIdentifier` of a scene's FMU: `sph_cosim_` and the scene name with every character
/// that is not an ASCII letter, digit or underscore replaced by `_` (a C identifier, and the name of
/// the shared library in `binaries/`).
pub fn model_identifier(scene_name: &str) -> String {
    let tail: String = scene_name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("sph_cosim_{tail}")
}

/// The instantiation token of the FMU made from scene TOML `source`: a digest of the text and the
/// engine's version, so that the library refuses a `modelDescription.xml` of another scene or build.
pub fn instantiation_token(source: &str) -> String {
    let digest = crate::session::snapshot::fnv1a64(source.as_bytes());
    format!("{{sph-cosim-{}-{digest:016x}}}", env!("CARGO_PKG_VERSION"))
}

/// A number as `xs:double`: the shortest text that reads back to the same bits.
fn number(x: Real) -> String {
    format!("{x:?}")
}

/// The SI base-unit exponents of a unit written as products and quotients of `m`, `s`, `kg`, `rad`,
/// `N`, `Pa`, `J`, `W` and `Hz`, each with an optional integer power (`m2/s`, `m/s^2`); `None` for
/// anything else. Order: kg, m, s, rad.
fn base_unit(unit: &str) -> Option<[i32; 4]> {
    let mut e = [0i32; 4];
    if unit == "1" {
        return Some(e);
    }
    for (k, part) in unit.split('/').enumerate() {
        if k > 1 {
            return None;
        }
        let sign = if k == 0 { 1 } else { -1 };
        for factor in part.split(['*', '.', ' ']).filter(|f| !f.is_empty()) {
            let symbol: String = factor
                .chars()
                .take_while(|c| c.is_ascii_alphabetic())
                .collect();
            let power = factor[symbol.len()..].trim_start_matches('^');
            let power: i32 = if power.is_empty() {
                1
            } else {
                power.parse().ok()?
            };
            let unit: [i32; 4] = match symbol.as_str() {
                "kg" => [1, 0, 0, 0],
                "m" => [0, 1, 0, 0],
                "s" => [0, 0, 1, 0],
                "rad" => [0, 0, 0, 1],
                "Hz" => [0, 0, -1, 0],
                "N" => [1, 1, -2, 0],
                "Pa" => [1, -1, -2, 0],
                "J" => [1, 2, -2, 0],
                "W" => [1, 2, -3, 0],
                _ => return None,
            };
            for (a, b) in e.iter_mut().zip(unit) {
                *a += sign * power * b;
            }
        }
    }
    Some(e)
}

/// FMI causality and variability of a variable (time is the independent variable).
fn causality_and_variability(v: &Variable) -> (&'static str, &'static str) {
    match v.causality {
        Causality::Output if v.is_time() => ("independent", "continuous"),
        Causality::Output => ("output", "continuous"),
        Causality::Input => ("input", "continuous"),
        Causality::Parameter if v.tunable => ("parameter", "tunable"),
        Causality::Parameter => ("parameter", "fixed"),
    }
}

/// `modelDescription.xml` for `sim` (built from its scene with the FMU's overrides): the model
/// name and description of the scene, `token` from [`instantiation_token`], and a
/// `DefaultExperiment` from 0 to the scene's `time.end` with the suggested communication step.
pub fn model_description(sim: &Simulation, token: &str) -> Result<String, FmiError> {
    let scene = sim.scene();
    let identifier = model_identifier(&scene.name);
    let variables = sim.variables().all();
    let mut units: Vec<&str> = variables
        .iter()
        .map(|v| v.unit.as_str())
        .filter(|u| !u.is_empty())
        .collect();
    units.sort_unstable();
    units.dedup();
    let generation_tool = format!("sph-cosim {}", env!("CARGO_PKG_VERSION"));
    let stop = number(scene.time.end);
    let step = number(sim.suggested_step());

    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    let xml = |e: quick_xml::Error| FmiError::error(format!("writing modelDescription.xml: {e}"));
    w.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)))
        .map_err(xml)?;
    w.create_element("fmiModelDescription")
        .with_attributes([
            ("fmiVersion", FMI_VERSION),
            ("modelName", scene.name.as_str()),
            ("description", scene.description.as_str()),
            ("generationTool", generation_tool.as_str()),
            ("instantiationToken", token),
            ("variableNamingConvention", "flat"),
        ])
        .write_inner_content(|w| {
            w.create_element("CoSimulation")
                .with_attributes([
                    ("modelIdentifier", identifier.as_str()),
                    ("canGetAndSetFMUState", "true"),
                    ("canSerializeFMUState", "true"),
                    ("canHandleVariableCommunicationStepSize", "true"),
                    ("providesIntermediateUpdate", "false"),
                    ("mightReturnEarlyFromDoStep", "false"),
                    ("canReturnEarlyAfterIntermediateUpdate", "false"),
                    ("hasEventMode", "false"),
                ])
                .write_empty()?;
            w.create_element("UnitDefinitions")
                .write_inner_content(|w| {
                    for unit in &units {
                        let element = w.create_element("Unit").with_attribute(("name", *unit));
                        match base_unit(unit) {
                            Some(e) => {
                                element.write_inner_content(|w| {
                                    let names = ["kg", "m", "s", "rad"];
                                    let powers: Vec<(String, String)> = names
                                        .iter()
                                        .zip(e)
                                        .filter(|(_, p)| *p != 0)
                                        .map(|(n, p)| ((*n).to_string(), p.to_string()))
                                        .collect();
                                    w.create_element("BaseUnit")
                                        .with_attributes(
                                            powers.iter().map(|(n, p)| (n.as_str(), p.as_str())),
                                        )
                                        .write_empty()?;
                                    Ok::<(), quick_xml::Error>(())
                                })?;
                            }
                            None => {
                                element.write_empty()?;
                            }
                        }
                    }
                    Ok::<(), quick_xml::Error>(())
                })?;
            w.create_element("LogCategories").write_inner_content(|w| {
                for (name, description) in LOG_CATEGORIES {
                    w.create_element("Category")
                        .with_attributes([("name", *name), ("description", *description)])
                        .write_empty()?;
                }
                Ok::<(), quick_xml::Error>(())
            })?;
            w.create_element("DefaultExperiment")
                .with_attributes([
                    ("startTime", "0.0"),
                    ("stopTime", stop.as_str()),
                    ("stepSize", step.as_str()),
                ])
                .write_empty()?;
            w.create_element("ModelVariables")
                .write_inner_content(|w| {
                    for v in variables {
                        let (causality, variability) = causality_and_variability(v);
                        let mut attributes = vec![
                            ("name", v.name.clone()),
                            ("valueReference", v.value_reference.to_string()),
                            ("description", v.description.clone()),
                            ("causality", causality.to_string()),
                            ("variability", variability.to_string()),
                        ];
                        if causality == "output" {
                            attributes.push(("initial", "calculated".to_string()));
                        }
                        if matches!(causality, "input" | "parameter") {
                            attributes.push(("start", number(v.start)));
                        }
                        if v.min.is_finite() {
                            attributes.push(("min", number(v.min)));
                        }
                        if v.max.is_finite() {
                            attributes.push(("max", number(v.max)));
                        }
                        if !v.unit.is_empty() {
                            attributes.push(("unit", v.unit.clone()));
                        }
                        w.create_element("Float64")
                            .with_attributes(attributes.iter().map(|(k, x)| (*k, x.as_str())))
                            .write_empty()?;
                    }
                    Ok::<(), quick_xml::Error>(())
                })?;
            w.create_element("ModelStructure")
                .write_inner_content(|w| {
                    let outputs = variables
                        .iter()
                        .filter(|v| causality_and_variability(v).0 == "output");
                    for element in ["Output", "InitialUnknown"] {
                        for v in outputs.clone() {
                            w.create_element(element)
                                .with_attribute((
                                    "valueReference",
                                    v.value_reference.to_string().as_str(),
                                ))
                                .write_empty()?;
                        }
                    }
                    Ok::<(), quick_xml::Error>(())
                })?;
            Ok::<(), quick_xml::Error>(())
        })
        .map_err(xml)?;
    let mut bytes = w.into_inner();
    bytes.push(b'\n');
    String::from_utf8(bytes).map_err(|e| FmiError::error(format!("modelDescription.xml: {e}")))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn units_reduce_to_si_base_units() {
        assert_eq!(base_unit("m/s"), Some([0, 1, -1, 0]));
        assert_eq!(base_unit("m2/s"), Some([0, 2, -1, 0]));
        assert_eq!(base_unit("N/m"), Some([1, 0, -2, 0]));
        assert_eq!(base_unit("W/m"), Some([1, 1, -3, 0]));
        assert_eq!(base_unit("rad/s"), Some([0, 0, -1, 1]));
        assert_eq!(base_unit("1"), Some([0, 0, 0, 0]));
        assert_eq!(base_unit("furlong"), None);
    }

    #[test]
    fn the_description_lists_every_variable_once_and_time_as_independent() {
        let source = crate::scene::Scene::load_source(
            "taylor_green",
            &["resolution.particles=12".to_string()],
        )
        .unwrap();
        let sim = Simulation::new(&source, &[], u64::MAX).unwrap();
        let token = instantiation_token(&source);
        let md = model_description(&sim, &token).unwrap();
        assert!(md.contains(r#"fmiVersion="3.0""#));
        assert!(md.contains(r#"modelIdentifier="sph_cosim_taylor_green""#));
        assert!(md.contains(&format!(r#"instantiationToken="{token}""#)));
        assert_eq!(md.matches("<Float64 ").count(), sim.variables().len());
        assert_eq!(md.matches(r#"causality="independent""#).count(), 1);
        assert!(md.contains(r#"name="c0""#) && md.contains(r#"variability="tunable""#));
        let outputs = sim.variables().all().len() - 1 - 4;
        assert_eq!(md.matches("<Output ").count(), outputs);
        assert_eq!(md.matches("<InitialUnknown ").count(), outputs);
    }

    #[test]
    fn identifiers_are_c_identifiers() {
        assert_eq!(
            model_identifier("fish-control 2"),
            "sph_cosim_fish_control_2"
        );
        assert_ne!(instantiation_token("a"), instantiation_token("b"));
    }
}
