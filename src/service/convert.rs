//! Conversions between the session types and the proto messages.

use super::proto;
use crate::math::Real;
use crate::session::{Causality, FieldArrays, StepDiagnostics, Variable, VariableTable};

/// A variable as the proto describes it.
pub fn variable(v: &Variable) -> proto::Variable {
    let causality = match v.causality {
        Causality::Parameter => proto::Causality::Parameter,
        Causality::Input => proto::Causality::Input,
        Causality::Output => proto::Causality::Output,
    };
    let mut description = v.description.clone();
    if v.causality == Causality::Parameter {
        description.push_str(if v.tunable {
            " [tunable: SetVariables may change it between steps]"
        } else {
            " [fixed after Init]"
        });
    }
    proto::Variable {
        name: v.name.clone(),
        value_reference: v.value_reference,
        causality: causality as i32,
        unit: v.unit.clone(),
        start: v.start,
        min: v.min,
        max: v.max,
        description,
    }
}

/// The model description of a variable table.
pub fn model(t: &VariableTable) -> proto::ModelDescription {
    proto::ModelDescription {
        variables: t.all().iter().map(variable).collect(),
    }
}

/// (value reference, value) pairs as proto values.
pub fn values(v: &[(u32, Real)]) -> Vec<proto::VariableValue> {
    v.iter()
        .map(|&(value_reference, value)| proto::VariableValue {
            value_reference,
            value,
        })
        .collect()
}

/// Proto values as (value reference, value) pairs.
pub fn pairs(v: &[proto::VariableValue]) -> Vec<(u32, Real)> {
    v.iter().map(|x| (x.value_reference, x.value)).collect()
}

/// Step diagnostics.
pub fn diagnostics(d: &StepDiagnostics) -> proto::Diagnostics {
    proto::Diagnostics {
        max_speed_over_c0: d.max_speed_over_c0,
        max_density_deviation: d.max_density_deviation,
        kinetic_energy: d.kinetic_energy,
        max_speed: d.max_speed,
        time_step: d.time_step,
        free_surface_particles: d.free_surface_particles,
        guard: d.guard.clone(),
    }
}

/// Bytes per particle of a chunk with every field (6 doubles, one u32, packing overhead).
const BYTES_PER_PARTICLE: usize = 6 * 8 + 5;

/// Particles per chunk so that a chunk stays under `max_bytes` (at least 1).
pub fn chunk_particles(max_bytes: usize) -> usize {
    ((max_bytes.saturating_sub(1024)) / BYTES_PER_PARTICLE).max(1)
}

/// Splits field arrays into chunks of at most `per_chunk` particles (one empty chunk for none).
pub fn field_chunks(time: Real, f: &FieldArrays, per_chunk: usize) -> Vec<proto::FieldChunk> {
    let total = f.count;
    let part = |v: &Vec<Real>, lo: usize, hi: usize| {
        if v.is_empty() {
            Vec::new()
        } else {
            v[lo..hi].to_vec()
        }
    };
    let mut out = Vec::new();
    let mut lo = 0;
    loop {
        let hi = (lo + per_chunk.max(1)).min(total);
        out.push(proto::FieldChunk {
            time,
            offset: lo as u64,
            total: total as u64,
            count: (hi - lo) as u64,
            x: part(&f.x, lo, hi),
            y: part(&f.y, lo, hi),
            u: part(&f.u, lo, hi),
            v: part(&f.v, lo, hi),
            pressure: part(&f.pressure, lo, hi),
            density: part(&f.density, lo, hi),
            kind: if f.kind.is_empty() {
                Vec::new()
            } else {
                f.kind[lo..hi].to_vec()
            },
            level: if f.level.is_empty() {
                Vec::new()
            } else {
                f.level[lo..hi].to_vec()
            },
        });
        lo = hi;
        if lo >= total {
            break;
        }
    }
    out
}

fn vec2(v: crate::math::Vector) -> proto::Vec2 {
    proto::Vec2 { x: v.x, y: v.y }
}

/// A solid's state and loads as `BodyForces`.
pub fn body_forces(r: &crate::session::BodyReport) -> proto::BodyForces {
    let (s, l) = (&r.state, &r.loads);
    proto::BodyForces {
        name: r.name.clone(),
        force: Some(vec2(l.force)),
        pressure_force: Some(vec2(l.pressure_force)),
        viscous_force: Some(vec2(l.viscous_force)),
        torque: l.torque,
        power: l.power,
        position: Some(vec2(s.pos)),
        angle: s.angle,
        velocity: Some(vec2(s.vel)),
        angular_velocity: s.omega,
        pressure_torque: l.pressure_torque,
        viscous_torque: l.viscous_torque,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn chunks_cover_the_particles_and_stay_under_the_limit() {
        let n = 10_007;
        let seq: Vec<Real> = (0..n).map(|k| k as Real).collect();
        let f = FieldArrays {
            count: n,
            x: seq.clone(),
            y: seq.clone(),
            u: seq.clone(),
            v: seq.clone(),
            pressure: seq.clone(),
            density: seq,
            kind: vec![2; n],
            level: vec![1; n],
        };
        let limit = 64 * 1024;
        let chunks = field_chunks(0.5, &f, chunk_particles(limit));
        let mut next = 0u64;
        for c in &chunks {
            assert_eq!(c.offset, next);
            assert_eq!(c.x.len() as u64, c.count);
            assert_eq!(c.x.first().copied(), Some(next as Real));
            assert!(c.encoded_len() < limit, "{} bytes", c.encoded_len());
            next += c.count;
        }
        assert_eq!(next, n as u64);
        assert!(chunks.len() > 1);
    }
}
