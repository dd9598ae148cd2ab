//! The exported state format: versioned, self-checking bytes that hold everything a session needs to
//! continue bit for bit on any server (the scene source, the values of the parameters and inputs, and
//! the solver state).
//!
//! Layout (all integers and floats little-endian):
//! ```text
//! magic        8 bytes  "SPHCOSIM"
//! version      u32      FORMAT_VERSION
//! payload_len  u64
//! payload      payload_len bytes:
//!   producer   string   crate name and version that wrote it (informative)
//!   scene      string   the scene TOML the session was built from (overrides applied)
//!   values     u32 count, then (u32 value reference, f64 value) for every parameter and input
//!   levels     u32      (version 4) particle levels: 1 for a uniform scene; then per level,
//!                       the finest first, the level's solver state:
//!   time       f64      solver time (bits exact)
//!   steps      u64      completed solver steps
//!   reorder    u64      steps since the last cell reordering
//!   n          u64      particles, then per field n entries:
//!              pos (2 f64), vel (2 f64), rho (f64), mass (f64), id (u32), acc (2 f64), drho (f64)
//!   solids     u32 count (version 2), then per solid 19 f64: the state x, y, θ, V_x, V_y, ω,
//!              a_x, a_y, α and the loads F_x, F_y, Fp_x, Fp_y, Fv_x, Fv_y, T, T_p, T_v, P
//!   deforming  u32 count (version 3), then per undulating solid 31 f64: four input ramps
//!              (amplitude, frequency, wavelength, bias: start, from, slope, to, duration each),
//!              the phase φ0, the recoil angle θ_d and the propulsion sums (cycle, time, thrust,
//!              speed, power, efficiency, mean thrust, mean speed, mean power)
//!   refinement (version 4, only with levels > 1) per level its particles' roles (n u8: 0 owner,
//!              1 buffer, 2 overlapped, 3 outside) and split marks (n u8: 0 or 1) and its next
//!              particle id (u32); then the counters splits, removals, fills, Shepard fills
//!              (4 u64) and the volume constraint's target A0 (u8 0 or 1, then f64 if 1);
//!              then (version 5) the following boxes' headings: u32 count, that many f64
//! checksum     u64      FNV-1a 64 of every byte before it
//! ```
//! A string is a u32 byte length and UTF-8 bytes. FNV-1a changes its state bijectively with every
//! byte, so any single corrupted byte changes the checksum.

use super::engine::EngineState;
use crate::body::undulation::Ramp;
use crate::body::{BodyLoads, BodyState, UndulationState};
use crate::math::{Real, Vector};
use crate::scene::validate::MAX_PARTICLES;
use crate::solver::refined::{RefinedState, RefinementStats};
use crate::solver::SolverState;
use crate::solver::{DeformationState, Propulsion};
use crate::sph::particles::ParticleSet;
use crate::sph::refinement::Role;

/// First bytes of every exported state.
pub const MAGIC: &[u8; 8] = b"SPHCOSIM";
/// The version this build writes. It also reads versions 1 (no solids), 2 (no deforming solids)
/// 3 (one level only) and 4 (no following boxes' headings).
pub const FORMAT_VERSION: u32 = 5;
/// The most particle levels a state may hold.
const MAX_LEVELS: usize = 16;
/// The most following boxes' headings a state may hold.
const MAX_FOLLOWERS: usize = 1024;
/// f64 values per deforming solid.
const DEFORMATION_VALUES: usize = 31;
const MAX_STRING: usize = 16 << 20;

/// What an exported state holds.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportedState {
    /// Who wrote it.
    pub producer: String,
    /// The scene TOML.
    pub scene: String,
    /// (value reference, value) of every parameter and input.
    pub values: Vec<(u32, Real)>,
    /// The solver state: a uniform scene's, or every level of a refined one.
    pub solver: EngineState,
}

/// Why bytes are not an exported state.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SnapshotError {
    /// Not this format at all.
    #[error("not an sph-cosim state (bad magic bytes)")]
    Foreign,
    /// Another version of the format.
    #[error("state format version {found} is not supported (this server reads version {FORMAT_VERSION})")]
    Version {
        /// The version in the bytes.
        found: u32,
    },
    /// Cut short or with a wrong checksum or length.
    #[error("corrupt state: {0}")]
    Corrupt(String),
}

/// FNV-1a, 64 bit.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn put_f64s(out: &mut Vec<u8>, v: impl Iterator<Item = Real>) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

fn put_vectors(out: &mut Vec<u8>, v: &[Vector]) {
    put_f64s(out, v.iter().flat_map(|p| [p.x, p.y]));
}

/// One level's solver state, in format order.
fn put_level(payload: &mut Vec<u8>, solver: &SolverState) {
    let p = &solver.particles;
    let n = p.pos.len();
    payload.reserve(n * 78 + 64);
    payload.extend_from_slice(&solver.time.to_le_bytes());
    payload.extend_from_slice(&solver.steps.to_le_bytes());
    payload.extend_from_slice(&solver.since_reorder.to_le_bytes());
    payload.extend_from_slice(&(n as u64).to_le_bytes());
    put_vectors(payload, &p.pos);
    put_vectors(payload, &p.vel);
    put_f64s(payload, p.rho.iter().copied());
    put_f64s(payload, p.mass.iter().copied());
    for id in &p.id {
        payload.extend_from_slice(&id.to_le_bytes());
    }
    put_vectors(payload, &p.acc);
    put_f64s(payload, p.drho.iter().copied());
    payload.extend_from_slice(&(solver.bodies.len() as u32).to_le_bytes());
    for (b, l) in solver.bodies.iter().zip(&solver.loads) {
        put_f64s(
            payload,
            [
                b.pos.x,
                b.pos.y,
                b.angle,
                b.vel.x,
                b.vel.y,
                b.omega,
                b.acc.x,
                b.acc.y,
                b.alpha,
                l.force.x,
                l.force.y,
                l.pressure_force.x,
                l.pressure_force.y,
                l.viscous_force.x,
                l.viscous_force.y,
                l.torque,
                l.pressure_torque,
                l.viscous_torque,
                l.power,
            ]
            .into_iter(),
        );
    }
    payload.extend_from_slice(&(solver.deformations.len() as u32).to_le_bytes());
    for d in &solver.deformations {
        put_f64s(payload, deformation_values(d).into_iter());
    }
}

/// Encodes a state.
pub fn encode(state: &ExportedState) -> Vec<u8> {
    let n = state.solver.particle_count();
    let mut payload = Vec::with_capacity(state.scene.len() + 128 + n * 78);
    put_str(&mut payload, &state.producer);
    put_str(&mut payload, &state.scene);
    payload.extend_from_slice(&(state.values.len() as u32).to_le_bytes());
    for &(vr, x) in &state.values {
        payload.extend_from_slice(&vr.to_le_bytes());
        payload.extend_from_slice(&x.to_le_bytes());
    }
    match &state.solver {
        EngineState::Uniform(level) => {
            payload.extend_from_slice(&1u32.to_le_bytes());
            put_level(&mut payload, level);
        }
        EngineState::Refined(r) => {
            payload.extend_from_slice(&(r.levels.len() as u32).to_le_bytes());
            for level in &r.levels {
                put_level(&mut payload, level);
            }
            for l in 0..r.levels.len() {
                let roles = r.roles.get(l).map_or(&[][..], Vec::as_slice);
                let split = r.split.get(l).map_or(&[][..], Vec::as_slice);
                payload.extend(roles.iter().map(|&x| x as u8));
                payload.extend(split.iter().map(|&x| x as u8));
                let next = r.next_id.get(l).copied().unwrap_or(0);
                payload.extend_from_slice(&next.to_le_bytes());
            }
            let st = &r.stats;
            for c in [st.splits, st.removals, st.fills, st.shepard_fills] {
                payload.extend_from_slice(&c.to_le_bytes());
            }
            match r.volume {
                None => payload.push(0),
                Some(a0) => {
                    payload.push(1);
                    payload.extend_from_slice(&a0.to_le_bytes());
                }
            }
            payload.extend_from_slice(&(r.headings.len() as u32).to_le_bytes());
            put_f64s(&mut payload, r.headings.iter().copied());
        }
    }

    let mut out = Vec::with_capacity(payload.len() + 28);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&payload);
    let sum = fnv1a64(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], SnapshotError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(SnapshotError::Corrupt(format!("cut short in {what}")));
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], SnapshotError> {
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    fn u32(&mut self, what: &str) -> Result<u32, SnapshotError> {
        Ok(u32::from_le_bytes(self.array(what)?))
    }

    fn u64(&mut self, what: &str) -> Result<u64, SnapshotError> {
        Ok(u64::from_le_bytes(self.array(what)?))
    }

    fn f64(&mut self, what: &str) -> Result<Real, SnapshotError> {
        Ok(Real::from_le_bytes(self.array(what)?))
    }

    fn string(&mut self, what: &str) -> Result<String, SnapshotError> {
        let len = self.u32(what)? as usize;
        if len > MAX_STRING {
            return Err(SnapshotError::Corrupt(format!(
                "{what} is {len} bytes long"
            )));
        }
        let s = self.take(len, what)?;
        String::from_utf8(s.to_vec())
            .map_err(|_| SnapshotError::Corrupt(format!("{what} is not UTF-8")))
    }

    fn f64s(&mut self, n: usize, what: &str) -> Result<Vec<Real>, SnapshotError> {
        (0..n).map(|_| self.f64(what)).collect()
    }

    fn vectors(&mut self, n: usize, what: &str) -> Result<Vec<Vector>, SnapshotError> {
        (0..n)
            .map(|_| Ok(Vector::new(self.f64(what)?, self.f64(what)?)))
            .collect()
    }
}

/// Decodes and checks bytes made by [`encode`].
pub fn decode(bytes: &[u8]) -> Result<ExportedState, SnapshotError> {
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(SnapshotError::Foreign);
    }
    let mut r = Reader {
        bytes,
        at: MAGIC.len(),
    };
    let version = r.u32("the version")?;
    if !(1..=FORMAT_VERSION).contains(&version) {
        return Err(SnapshotError::Version { found: version });
    }
    let len = r.u64("the payload length")?;
    let expected = (MAGIC.len() as u64 + 4 + 8)
        .checked_add(len)
        .and_then(|x| x.checked_add(8));
    if expected != Some(bytes.len() as u64) {
        return Err(SnapshotError::Corrupt(format!(
            "{} bytes, but the header announces a payload of {len} bytes",
            bytes.len()
        )));
    }
    let body_end = bytes.len() - 8;
    let mut tail = Reader {
        bytes,
        at: body_end,
    };
    let sum = tail.u64("the checksum")?;
    if sum != fnv1a64(&bytes[..body_end]) {
        return Err(SnapshotError::Corrupt("checksum mismatch".into()));
    }
    let mut r = Reader {
        bytes: &bytes[..body_end],
        at: r.at,
    };
    let producer = r.string("the producer")?;
    let scene = r.string("the scene")?;
    let nv = r.u32("the value count")? as usize;
    if nv > 1 << 20 {
        return Err(SnapshotError::Corrupt(format!("{nv} variable values")));
    }
    let values = (0..nv)
        .map(|_| Ok((r.u32("a value reference")?, r.f64("a value")?)))
        .collect::<Result<Vec<_>, SnapshotError>>()?;
    let levels = if version >= 4 {
        r.u32("the level count")? as usize
    } else {
        1
    };
    if !(1..=MAX_LEVELS).contains(&levels) {
        return Err(SnapshotError::Corrupt(format!("{levels} particle levels")));
    }
    let mut states = Vec::with_capacity(levels);
    for _ in 0..levels {
        states.push(read_level(&mut r, version, body_end)?);
    }
    let solver = if levels == 1 {
        EngineState::Uniform(states.remove(0))
    } else {
        let mut refined = RefinedState::default();
        for level in &states {
            let n = level.particles.len();
            let roles = r
                .take(n, "the particle roles")?
                .iter()
                .map(|&b| match b {
                    0 => Ok(Role::Owner),
                    1 => Ok(Role::Buffer),
                    2 => Ok(Role::Overlapped),
                    3 => Ok(Role::Outside),
                    _ => Err(SnapshotError::Corrupt(format!("particle role {b}"))),
                })
                .collect::<Result<Vec<_>, _>>()?;
            let split = r
                .take(n, "the split marks")?
                .iter()
                .map(|&b| match b {
                    0 => Ok(false),
                    1 => Ok(true),
                    _ => Err(SnapshotError::Corrupt(format!("split mark {b}"))),
                })
                .collect::<Result<Vec<_>, _>>()?;
            refined.roles.push(roles);
            refined.split.push(split);
            refined.next_id.push(r.u32("a next particle id")?);
        }
        refined.stats = RefinementStats {
            splits: r.u64("the split count")?,
            removals: r.u64("the removal count")?,
            fills: r.u64("the fill count")?,
            shepard_fills: r.u64("the Shepard fill count")?,
        };
        refined.volume = match r.take(1, "the volume flag")?[0] {
            0 => None,
            1 => Some(r.f64("the volume target")?),
            b => return Err(SnapshotError::Corrupt(format!("volume flag {b}"))),
        };
        if version >= 5 {
            let n = r.u32("the heading count")? as usize;
            if n > MAX_FOLLOWERS {
                return Err(SnapshotError::Corrupt(format!("{n} following boxes")));
            }
            refined.headings = r.f64s(n, "the following boxes' headings")?;
        }
        refined.levels = states;
        EngineState::Refined(refined)
    };
    if r.at != body_end {
        return Err(SnapshotError::Corrupt(format!(
            "{} bytes left over after the particles",
            body_end - r.at
        )));
    }
    Ok(ExportedState {
        producer,
        scene,
        values,
        solver,
    })
}

/// One level's solver state, in format order (solids from version 2, deforming solids from 3).
fn read_level(
    r: &mut Reader<'_>,
    version: u32,
    body_end: usize,
) -> Result<SolverState, SnapshotError> {
    let time = r.f64("the time")?;
    let steps = r.u64("the step count")?;
    let since_reorder = r.u64("the reorder counter")?;
    let n = r.u64("the particle count")?;
    if n as Real > MAX_PARTICLES || n.saturating_mul(76) > (body_end - r.at) as u64 {
        return Err(SnapshotError::Corrupt(format!(
            "{n} particles do not fit the payload"
        )));
    }
    let n = n as usize;
    let particles = ParticleSet {
        pos: r.vectors(n, "positions")?,
        vel: r.vectors(n, "velocities")?,
        rho: r.f64s(n, "densities")?,
        mass: r.f64s(n, "masses")?,
        id: (0..n).map(|_| r.u32("ids")).collect::<Result<_, _>>()?,
        acc: r.vectors(n, "accelerations")?,
        drho: r.f64s(n, "density rates")?,
    };
    let mut bodies = Vec::new();
    let mut loads = Vec::new();
    if version >= 2 {
        let nb = r.u32("the solid count")? as usize;
        if nb.saturating_mul(19 * 8) > body_end - r.at {
            return Err(SnapshotError::Corrupt(format!(
                "{nb} solids do not fit the payload"
            )));
        }
        for _ in 0..nb {
            let v = r.f64s(19, "a solid")?;
            let vec2 = |k: usize| Vector::new(v[k], v[k + 1]);
            bodies.push(BodyState {
                pos: vec2(0),
                angle: v[2],
                vel: vec2(3),
                omega: v[5],
                acc: vec2(6),
                alpha: v[8],
            });
            loads.push(BodyLoads {
                force: vec2(9),
                pressure_force: vec2(11),
                viscous_force: vec2(13),
                torque: v[15],
                pressure_torque: v[16],
                viscous_torque: v[17],
                power: v[18],
            });
        }
    }
    let mut deformations = Vec::new();
    if version >= 3 {
        let nd = r.u32("the deforming solid count")? as usize;
        if nd > bodies.len() || nd.saturating_mul(DEFORMATION_VALUES * 8) > body_end - r.at {
            return Err(SnapshotError::Corrupt(format!(
                "{nd} deforming solids do not fit the payload"
            )));
        }
        for _ in 0..nd {
            let v = r.f64s(DEFORMATION_VALUES, "a deforming solid")?;
            deformations.push(deformation_from(&v));
        }
    }
    Ok(SolverState {
        particles,
        time,
        steps,
        since_reorder,
        bodies,
        loads,
        deformations,
    })
}

/// The [`DEFORMATION_VALUES`] numbers of a deforming solid's state, in format order.
fn deformation_values(d: &DeformationState) -> [Real; DEFORMATION_VALUES] {
    let mut v = [0.0; DEFORMATION_VALUES];
    for (k, r) in d.undulation.ramps.iter().enumerate() {
        v[5 * k..5 * k + 5].copy_from_slice(&[r.start, r.from, r.slope, r.to, r.duration]);
    }
    let p = &d.propulsion;
    v[20..].copy_from_slice(&[
        d.undulation.phase0,
        d.angle,
        p.cycle,
        p.time,
        p.thrust,
        p.speed,
        p.power,
        p.froude_efficiency,
        p.mean_thrust,
        p.mean_speed,
        p.mean_power,
    ]);
    v
}

/// The inverse of [`deformation_values`] (`v` has [`DEFORMATION_VALUES`] entries).
fn deformation_from(v: &[Real]) -> DeformationState {
    let ramp = |k: usize| Ramp {
        start: v[5 * k],
        from: v[5 * k + 1],
        slope: v[5 * k + 2],
        to: v[5 * k + 3],
        duration: v[5 * k + 4],
    };
    DeformationState {
        undulation: UndulationState {
            ramps: [ramp(0), ramp(1), ramp(2), ramp(3)],
            phase0: v[20],
        },
        angle: v[21],
        propulsion: Propulsion {
            cycle: v[22],
            time: v[23],
            thrust: v[24],
            speed: v[25],
            power: v[26],
            froude_efficiency: v[27],
            mean_thrust: v[28],
            mean_speed: v[29],
            mean_power: v[30],
        },
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn sample() -> ExportedState {
        let n = 3;
        let particles = ParticleSet {
            pos: (0..n).map(|k| Vector::new(k as Real, 0.5)).collect(),
            vel: vec![Vector::new(0.1, -0.2); n],
            rho: vec![1.0; n],
            mass: vec![0.01; n],
            id: (0..n as u32).collect(),
            acc: vec![Vector::new(1e-3, 2e-3); n],
            drho: vec![-0.5; n],
        };
        ExportedState {
            producer: "test".into(),
            scene: "name = \"x\"".into(),
            values: vec![(4, 0.01), (6, -1.5)],
            solver: EngineState::Uniform(SolverState {
                particles,
                time: 0.1 + 0.2,
                steps: 7,
                since_reorder: 3,
                bodies: vec![BodyState {
                    pos: Vector::new(0.5, 0.25),
                    angle: 0.1,
                    omega: -2.0,
                    ..Default::default()
                }],
                loads: vec![BodyLoads {
                    force: Vector::new(3.0, -1.0),
                    power: 0.5,
                    ..Default::default()
                }],
                deformations: vec![DeformationState {
                    undulation: UndulationState {
                        ramps: [Ramp {
                            start: 0.25,
                            from: 1.0,
                            slope: -0.5,
                            to: 2.0,
                            duration: 0.125,
                        }; 4],
                        phase0: 3.5,
                    },
                    angle: -0.01,
                    propulsion: Propulsion {
                        cycle: 4.0,
                        froude_efficiency: 0.3,
                        ..Default::default()
                    },
                }],
            }),
        }
    }

    /// The sample's solver as the finest of two levels, with a coarser one, roles and marks.
    fn refined_sample() -> ExportedState {
        let mut s = sample();
        let EngineState::Uniform(fine) = s.solver.clone() else {
            unreachable!()
        };
        let mut coarse = fine.clone();
        coarse.particles.pos.truncate(2);
        coarse.particles.vel.truncate(2);
        coarse.particles.rho.truncate(2);
        coarse.particles.mass = vec![0.04; 2];
        coarse.particles.id = vec![1 << 28, (1 << 28) | 1];
        coarse.particles.acc.truncate(2);
        coarse.particles.drho.truncate(2);
        s.solver = EngineState::Refined(RefinedState {
            levels: vec![fine, coarse],
            roles: vec![
                vec![Role::Owner, Role::Owner, Role::Buffer],
                vec![Role::Owner, Role::Overlapped],
            ],
            split: vec![vec![false; 3], vec![true, false]],
            next_id: vec![3, 2],
            stats: RefinementStats {
                splits: 1,
                removals: 2,
                fills: 30,
                shepard_fills: 4,
            },
            volume: Some(0.75),
            headings: vec![3.0, 3.1],
        });
        s
    }

    #[test]
    fn round_trip_is_exact() {
        let s = sample();
        assert_eq!(decode(&encode(&s)).unwrap(), s);
        let r = refined_sample();
        assert_eq!(decode(&encode(&r)).unwrap(), r);
        let EngineState::Refined(mut st) = r.solver else {
            unreachable!()
        };
        st.volume = None;
        let r = ExportedState {
            solver: EngineState::Refined(st),
            ..sample()
        };
        assert_eq!(decode(&encode(&r)).unwrap(), r);
    }

    /// A version-3 state (one level, no level count) still reads, as a uniform scene's.
    #[test]
    fn version_3_reads_as_one_level() {
        let s = sample();
        let v4 = encode(&s);
        let at = 8 + 4 + 8 + (4 + s.producer.len()) + (4 + s.scene.len()) + 4 + 12 * s.values.len();
        assert_eq!(v4[at..at + 4], 1u32.to_le_bytes());
        let mut payload = v4[20..at].to_vec();
        payload.extend_from_slice(&v4[at + 4..v4.len() - 8]);
        let mut v3 = Vec::new();
        v3.extend_from_slice(MAGIC);
        v3.extend_from_slice(&3u32.to_le_bytes());
        v3.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        v3.extend_from_slice(&payload);
        let sum = fnv1a64(&v3);
        v3.extend_from_slice(&sum.to_le_bytes());
        assert_eq!(decode(&v3).unwrap(), s);
    }

    /// A version-4 refined state (no headings) still reads, with no headings (the boxes are then
    /// placed at their bodies' angles).
    #[test]
    fn version_4_reads_without_headings() {
        let s = refined_sample();
        let v5 = encode(&s);
        let EngineState::Refined(r) = &s.solver else {
            unreachable!()
        };
        let cut = 4 + 8 * r.headings.len();
        let payload = &v5[20..v5.len() - 8 - cut];
        let mut v4 = Vec::new();
        v4.extend_from_slice(MAGIC);
        v4.extend_from_slice(&4u32.to_le_bytes());
        v4.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        v4.extend_from_slice(payload);
        let sum = fnv1a64(&v4);
        v4.extend_from_slice(&sum.to_le_bytes());
        let mut want = s.clone();
        if let EngineState::Refined(r) = &mut want.solver {
            r.headings.clear();
        }
        assert_eq!(decode(&v4).unwrap(), want);
    }

    #[test]
    fn every_single_byte_corruption_is_rejected() {
        let refined = encode(&refined_sample());
        for k in 0..refined.len() {
            let mut b = refined.clone();
            b[k] ^= 0x40;
            assert!(decode(&b).is_err(), "byte {k} flipped was accepted");
        }
        let bytes = encode(&sample());
        for k in 0..bytes.len() {
            let mut b = bytes.clone();
            b[k] ^= 0x40;
            assert!(decode(&b).is_err(), "byte {k} flipped was accepted");
        }
        for cut in [0, 5, 12, bytes.len() / 2, bytes.len() - 1] {
            assert!(decode(&bytes[..cut]).is_err());
        }
        assert_eq!(
            decode(b"PK\x03\x04 a zip file"),
            Err(SnapshotError::Foreign)
        );
        let mut next = bytes.clone();
        next[8] = FORMAT_VERSION as u8 + 1;
        assert_eq!(
            decode(&next),
            Err(SnapshotError::Version {
                found: FORMAT_VERSION + 1
            })
        );
    }
}
