//! Filling one level's companions (buffer or overlapped particles) from another level's owners by
//! the linear fit of [`super::interpolation`]: u, ρ and the rates Du/Dt, Dρ/Dt.
//!
//! For a companion i at x_i, with the owners j of the source level (kernel of that level's h):
//! f_i = Σ_j ψ_j(x_i) f_j for f ∈ {u, ρ, Du/Dt, Dρ/Dt}. Each companion is filled from the
//! source arrays alone, so the pass is a gather, parallel without locks, and its result does not
//! depend on the thread count.

use rayon::prelude::*;

use super::cells::CellIndex;
use super::interpolation::{LinearFit, MlsError};
use super::region::Role;
use crate::math::{Matrix, Vector};
use crate::sph::kernel::WendlandC2;
use crate::sph::neighbors::Metric;
use crate::sph::particles::ParticleSet;

/// The source level: its particles, their roles, its kernel and a cell index built on its
/// positions with a radius of at least the kernel support.
#[derive(Debug, Clone, Copy)]
pub struct SourceLevel<'a> {
    /// The source level's particles.
    pub particles: &'a ParticleSet,
    /// Their roles (only owners are sources).
    pub roles: &'a [Role],
    /// The source level's kernel.
    pub kernel: &'a WendlandC2,
    /// The index of `particles.pos`.
    pub index: &'a CellIndex,
}

/// ∇u at particle k of a level from that level's owners by the linear fit:
/// G_ab = Σ_j u_j,a γ_j,b (zero where the fit falls back to Shepard or has no source).
pub fn velocity_gradient<M: Metric>(source: SourceLevel<'_>, x: Vector, metric: &M) -> Matrix {
    let src = source.particles;
    let volume = |j: usize| src.mass[j] / src.rho[j];
    let mut b = LinearFit::builder(source.kernel);
    source.index.for_each_near(x, &src.pos, metric, |j, d| {
        if source.roles[j] == Role::Owner {
            b.add(d, volume(j));
        }
    });
    let Ok(fit) = b.finish(x) else {
        return Matrix::zeros();
    };
    let mut g = Matrix::zeros();
    source.index.for_each_near(x, &src.pos, metric, |j, d| {
        if source.roles[j] == Role::Owner {
            g += src.vel[j] * fit.gradient_weight(d, volume(j)).transpose();
        }
    });
    g
}

/// How many companions were filled, and how many of them by the Shepard fallback.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FillCount {
    /// Companions filled.
    pub filled: usize,
    /// Of them, filled by Shepard (a fit that was not well posed).
    pub shepard: usize,
}

/// Fills every particle of `targets` whose role is `which` from the owners of `source`; an
/// overlapped companion (`which` = [`Role::Overlapped`], `source` the next finer level) also from
/// the source's overlapped particles, which carry the flow of still finer levels where `source`
/// has no owners (a level-2 particle inside the level-0 box, with three levels or more). Those
/// must be filled first: the levels are filled from the finest up.
///
/// A companion with no owner within the source kernel's support is an error naming the first such
/// companion (by index); the companions are then partly filled, so the caller undoes the step.
pub fn fill_companions<M: Metric>(
    targets: &mut ParticleSet,
    roles: &[Role],
    which: Role,
    source: SourceLevel<'_>,
    metric: &M,
) -> Result<FillCount, MlsError> {
    debug_assert!(source.index.radius() >= source.kernel.support());
    let src = source.particles;
    let volume = |j: usize| src.mass[j] / src.rho[j];
    let owner = |j: usize| {
        let r = source.roles[j];
        r == Role::Owner || (which == Role::Overlapped && r == Role::Overlapped)
    };
    let ParticleSet {
        pos,
        vel,
        rho,
        acc,
        drho,
        ..
    } = targets;
    let outcome = pos
        .par_iter()
        .zip(vel.par_iter_mut())
        .zip(rho.par_iter_mut())
        .zip(acc.par_iter_mut().zip(drho.par_iter_mut()))
        .zip(roles.par_iter())
        .enumerate()
        .with_min_len(256)
        .map(|(i, ((((&x, u), r), (a, dr)), &role))| {
            if role != which {
                return Ok(FillCount::default());
            }
            let mut b = LinearFit::builder(source.kernel);
            source.index.for_each_near(x, &src.pos, metric, |j, d| {
                if owner(j) {
                    b.add(d, volume(j));
                }
            });
            let fit = b.finish(x).map_err(|e| (i, e))?;
            let (mut su, mut sr, mut sa, mut sd) = (Vector::zeros(), 0.0, Vector::zeros(), 0.0);
            source.index.for_each_near(x, &src.pos, metric, |j, d| {
                if owner(j) {
                    let w = fit.weight(d, volume(j));
                    su += src.vel[j] * w;
                    sr += src.rho[j] * w;
                    sa += src.acc[j] * w;
                    sd += src.drho[j] * w;
                }
            });
            *u = su;
            *r = sr;
            *a = sa;
            *dr = sd;
            Ok(FillCount {
                filled: 1,
                shepard: usize::from(!fit.is_linear()),
            })
        })
        .reduce(
            || Ok(FillCount::default()),
            |a: Result<FillCount, (usize, MlsError)>, b| match (a, b) {
                (Ok(x), Ok(y)) => Ok(FillCount {
                    filled: x.filled + y.filled,
                    shepard: x.shepard + y.shepard,
                }),
                (Err(x), Err(y)) => Err(if x.0 <= y.0 { x } else { y }),
                (Err(x), Ok(_)) | (Ok(_), Err(x)) => Err(x),
            },
        );
    outcome.map_err(|(_, e)| e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Real;
    use crate::sph::neighbors::{OpenMetric, SearchBox};
    use crate::sph::refinement::{level_sites, LevelMap, Levels, OrientedBox, Site};

    fn source<'a>(
        particles: &'a ParticleSet,
        roles: &'a [Role],
        kernel: &'a WendlandC2,
        index: &'a CellIndex,
    ) -> SourceLevel<'a> {
        SourceLevel {
            particles,
            roles,
            kernel,
            index,
        }
    }

    fn set_of(sites: &[Site], dx: Real, field: impl Fn(Vector) -> (Vector, Real)) -> ParticleSet {
        let mut p = ParticleSet::with_capacity(sites.len());
        for s in sites {
            let (u, rho) = field(s.pos);
            p.push(s.pos, u, rho, rho * dx * dx);
        }
        p
    }

    #[test]
    fn companions_take_a_linear_field_exactly_from_the_other_level() {
        let levels = Levels::new(0.05, 2).unwrap();
        let (min, max) = (Vector::new(0.0, 0.0), Vector::new(2.0, 1.0));
        let fine = OrientedBox::axis_aligned(Vector::new(0.6, 0.3), Vector::new(1.4, 0.7)).unwrap();
        let map = LevelMap::new(levels, vec![(fine, 0)]).unwrap();
        let (fs, cs) = (
            level_sites(&map, 0, min, max, |_| true),
            level_sites(&map, 1, min, max, |_| true),
        );
        let g = Matrix::new(0.4, -1.3, 0.9, -0.4);
        let exact = |x: Vector| {
            (
                Vector::new(0.2, -0.1) + g * x,
                1000.0 + 3.0 * x.x - 2.0 * x.y,
            )
        };
        let stale = |_: Vector| (Vector::new(9.0, 9.0), 1.0);
        // Owners hold the field; companions start stale.
        let init = |sites: &[Site], dx: Real| {
            let mut p = set_of(sites, dx, exact);
            for (k, s) in sites.iter().enumerate() {
                if s.role != Role::Owner {
                    let (u, r) = stale(s.pos);
                    p.vel[k] = u;
                    p.rho[k] = r;
                }
            }
            p
        };
        let (mut f, mut c) = (init(&fs, 0.05), init(&cs, 0.1));
        let froles: Vec<Role> = fs.iter().map(|s| s.role).collect();
        let croles: Vec<Role> = cs.iter().map(|s| s.role).collect();
        let search = SearchBox {
            min,
            max,
            periodic: [false, false],
        };
        let (kf, kc) = (WendlandC2::new(levels.h(0)), WendlandC2::new(levels.h(1)));
        let mut ic = CellIndex::new(kc.support(), &search).unwrap();
        ic.build(&c.pos);
        let mut ifine = CellIndex::new(kf.support(), &search).unwrap();
        ifine.build(&f.pos);
        let n = fill_companions(
            &mut f,
            &froles,
            Role::Buffer,
            source(&c, &croles, &kc, &ic),
            &OpenMetric,
        )
        .unwrap();
        assert_eq!(
            n.filled,
            froles.iter().filter(|&&r| r == Role::Buffer).count()
        );
        let m = fill_companions(
            &mut c,
            &croles,
            Role::Overlapped,
            source(&f, &froles, &kf, &ifine),
            &OpenMetric,
        )
        .unwrap();
        assert_eq!(m.filled, 32);
        assert_eq!(m.shepard, 0);
        for (p, sites) in [(&f, &fs), (&c, &cs)] {
            for (k, s) in sites.iter().enumerate() {
                let (u, rho) = exact(s.pos);
                assert!((p.vel[k] - u).norm() < 1e-10, "{:?} at {}", s.role, s.pos);
                assert!((p.rho[k] - rho).abs() < 1e-9);
            }
        }
        // The coarse owners' gradient at a coarse point, and at a fine buffer point.
        for x in [cs[0].pos, fs[fs.len() / 2].pos] {
            let src = source(&c, &croles, &kc, &ic);
            assert!((velocity_gradient(src, x, &OpenMetric) - g).norm() < 1e-9);
        }
        // A companion beyond every owner's reach is named.
        let lonely = [Site {
            pos: Vector::new(5.0, 5.0),
            role: Role::Buffer,
        }];
        let mut l = set_of(&lonely, 0.05, exact);
        let err = fill_companions(
            &mut l,
            &[Role::Buffer],
            Role::Buffer,
            source(&c, &croles, &kc, &ic),
            &OpenMetric,
        );
        assert_eq!(err, Err(MlsError::NoSources { x: 5.0, y: 5.0 }));
    }

    #[test]
    fn a_coarsest_particle_inside_the_finest_box_is_filled_through_the_middle_level() {
        // Three levels: the level-2 particles inside the level-0 box have no level-1 owner near
        // them; they are filled from the level-1 overlapped particles, filled before from level 0.
        let levels = Levels::new(0.05, 3).unwrap();
        let (min, max) = (Vector::new(0.0, 0.0), Vector::new(4.0, 3.0));
        let b0 = OrientedBox::axis_aligned(Vector::new(1.6, 1.2), Vector::new(2.4, 1.8)).unwrap();
        let b1 = OrientedBox::axis_aligned(Vector::new(0.8, 0.4), Vector::new(3.2, 2.6)).unwrap();
        let map = LevelMap::new(levels, vec![(b0, 0), (b1, 1)]).unwrap();
        let g = Matrix::new(0.4, -1.3, 0.9, -0.4);
        let exact = |x: Vector| {
            (
                Vector::new(0.2, -0.1) + g * x,
                1000.0 + 3.0 * x.x - 2.0 * x.y,
            )
        };
        let search = SearchBox {
            min,
            max,
            periodic: [false, false],
        };
        let mut sets = Vec::new();
        for l in 0..3 {
            let sites = level_sites(&map, l, min, max, |_| true);
            let dx = levels.dx(l);
            let mut p = set_of(&sites, dx, exact);
            for (k, st) in sites.iter().enumerate() {
                if st.role == Role::Overlapped {
                    p.vel[k] = Vector::new(9.0, 9.0);
                    p.rho[k] = 1.0;
                }
            }
            let roles: Vec<Role> = sites.iter().map(|s| s.role).collect();
            let kernel = WendlandC2::new(levels.h(l));
            let mut index = CellIndex::new(kernel.support(), &search).unwrap();
            index.build(&p.pos);
            sets.push((p, roles, kernel, index));
        }
        let deep = sets[2]
            .0
            .pos
            .iter()
            .zip(&sets[2].1)
            .filter(|&(&x, &r)| r == Role::Overlapped && b0.signed_distance(x) < -0.3)
            .count();
        assert!(deep > 0);
        for l in 1..3 {
            let (fine, rest) = sets.split_at_mut(l);
            let (f, fr, fk, fi) = &fine[l - 1];
            let (c, cr, _, _) = &mut rest[0];
            fill_companions(c, cr, Role::Overlapped, source(f, fr, fk, fi), &OpenMetric).unwrap();
        }
        let (c, roles, _, _) = &sets[2];
        for (k, role) in roles.iter().enumerate() {
            let (u, rho) = exact(c.pos[k]);
            assert!((c.vel[k] - u).norm() < 1e-9, "{role:?} at {}", c.pos[k]);
            assert!((c.rho[k] - rho).abs() < 1e-8);
        }
    }
}
