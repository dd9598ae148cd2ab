//! The validation cases with solids (spec §12, issue 4): hydrostatic tank, dam break, lid-driven
//! cavity and floating box. Each runs its scene, samples what it measures, and returns its metrics.

use std::collections::BTreeMap;

use crate::body::shape::polygon_area;
use crate::body::{Shape, Walls};
use crate::math::{Real, Rotation, Vector, PI};
use crate::scene::bodies::Placed;
use crate::scene::{Region, Scene, ShapeDecl};
use crate::solver::{Solver, StepError};
use crate::sph::eos;
use crate::sph::kernel::WendlandC2;

/// Metrics by name.
pub type Metrics = BTreeMap<String, Real>;

/// Runs `solver` to `end`, calling `sample` at `samples` equally spaced times (the last at `end`).
pub fn run_sampled(
    solver: &mut Solver,
    end: Real,
    samples: usize,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    mut sample: impl FnMut(&Solver),
) -> Result<(), StepError> {
    let n = samples.max(1);
    for k in 1..=n {
        let t = end * k as Real / n as Real;
        solver.advance_to(t, |s| progress(s, end))?;
        sample(solver);
    }
    Ok(())
}

/// The pressure at a point by the ghost formula of spec §7, p(x) = Σ_i [p_i + ρ_i (−f)·(r_i − x)] W /
/// Σ W over the fluid: a wall probe that extends the fluid's pressure to the wall with the body force.
/// `None` where no fluid particle is within 2h.
pub fn pressure_probe(scene: &Scene, solver: &Solver, x: Vector) -> Option<Real> {
    let fluid = scene.fluid_params();
    let kernel = WendlandC2::new(fluid.h);
    let f = Vector::new(scene.fluid.gravity[0], scene.fluid.gravity[1]);
    let p = solver.particles();
    let support2 = kernel.support() * kernel.support();
    let (mut num, mut den) = (0.0, 0.0);
    for (r, &rho) in p.pos.iter().zip(&p.rho) {
        let d = r - x;
        let r2 = d.norm_squared();
        if r2 < support2 {
            let w = kernel.value(r2.sqrt());
            num += (eos::pressure(&fluid, rho) - fluid.background_pressure - rho * f.dot(&d)) * w;
            den += w;
        }
    }
    (den > 0.0).then(|| num / den)
}

/// The velocity at a point by the Shepard sum over fluid particles and the ghosts' u_j^visc (the
/// no-slip extension: the wall value is reproduced at the wall).
pub fn velocity_probe(scene: &Scene, solver: &Solver, x: Vector) -> Vector {
    let kernel = WendlandC2::new(scene.fluid_params().h);
    let support2 = kernel.support() * kernel.support();
    let (mut num, mut den) = (Vector::zeros(), 0.0);
    let mut add = |r: &Vector, u: &Vector| {
        let r2 = (r - x).norm_squared();
        if r2 < support2 {
            let w = kernel.value(r2.sqrt());
            num += u * w;
            den += w;
        }
    };
    let p = solver.particles();
    for (r, u) in p.pos.iter().zip(&p.vel) {
        add(r, u);
    }
    if let Some(b) = solver.boundary() {
        for (r, u) in b.pos.iter().zip(&b.visc_vel) {
            add(r, u);
        }
    }
    if den > 0.0 {
        num / den
    } else {
        Vector::zeros()
    }
}

/// The scene's first wall enclosure (every solid case has one; a unit box otherwise).
fn walls_of(scene: &Scene) -> Walls {
    scene
        .body
        .iter()
        .find_map(|b| match b.placed() {
            Placed::Walls(w) => Some(w),
            _ => None,
        })
        .unwrap_or(Walls {
            min: Vector::zeros(),
            max: Vector::new(1.0, 1.0),
            sides: [true; 4],
            angle: 0.0,
        })
}

/// |g| of the scene.
pub(super) fn gravity(scene: &Scene) -> Real {
    Vector::new(scene.fluid.gravity[0], scene.fluid.gravity[1]).norm()
}

fn fluid_top(scene: &Scene) -> Real {
    scene
        .region
        .iter()
        .map(|r| match r {
            Region::Rectangle { max, .. } => max[1],
            Region::Circle { center, radius } => center[1] + radius,
        })
        .fold(Real::NEG_INFINITY, Real::max)
}

/// `hydrostatic`: the bottom pressure from wall probes on the middle half of the bottom, averaged
/// over the last tenth of the run, against ρ0 g (H − y) at each probe (H the free-surface level;
/// the tank may be turned by its walls' angle, and the probes with it); the largest particle speed
/// over that time in units of √(g H₀), H₀ the depth at the lowest corner of the bottom.
pub fn hydrostatic(
    scene: &Scene,
    solver: &mut Solver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<(), StepError> {
    let end = scene.time.end;
    let g = gravity(scene);
    let level = fluid_top(scene);
    let w = walls_of(scene);
    let width = w.max.x - w.min.x;
    let probes: Vec<Vector> = (0..11)
        .map(|k| {
            w.to_world(Vector::new(
                w.min.x + width * (0.25 + 0.05 * k as Real),
                w.min.y,
            ))
        })
        .collect();
    let lowest = w
        .to_world(w.min)
        .y
        .min(w.to_world(Vector::new(w.max.x, w.min.y)).y);
    let depth = level - lowest;
    let samples = 200;
    let (mut p_sum, mut exact_sum, mut p_count, mut speed, mut k) =
        (0.0, 0.0, 0usize, 0.0f64, 0usize);
    let mut bottom_force = 0.0;
    run_sampled(solver, end, samples, progress, |s| {
        k += 1;
        if k > samples - samples / 10 {
            for x in &probes {
                if let Some(p) = pressure_probe(scene, s, *x) {
                    p_sum += p;
                    exact_sum += scene.fluid.density * g * (level - x.y);
                    p_count += 1;
                }
            }
            speed = speed.max(s.diagnostics().max_speed);
            bottom_force += s.body_loads(0).map_or(0.0, |l| -l.force.y);
        }
    })?;
    let n = p_count.max(1) as Real;
    let exact = exact_sum / n;
    let mean = p_sum / n;
    let weight = solver.particles().mass.iter().sum::<Real>() * g;
    metrics.insert("bottom_pressure_exact".into(), exact);
    metrics.insert("bottom_pressure_sph".into(), mean);
    metrics.insert(
        "bottom_pressure_rel_error".into(),
        (mean - exact).abs() / exact,
    );
    metrics.insert("max_speed_over_sqrt_gh".into(), speed / (g * depth).sqrt());
    // The tank carries the water's weight: the load on it against Σ m g.
    let load = bottom_force / (samples / 10).max(1) as Real;
    metrics.insert("tank_load_over_weight".into(), load / weight);
    metrics.insert(
        "max_density_deviation".into(),
        solver.diagnostics().max_density_deviation,
    );
    Ok(())
}

/// Martin & Moyce 1952 (n² = 2), T = t √(2g/a), Z = front/a: a copy of
/// `../shared/reference/martin_moyce_1952.csv`, embedded.
const MARTIN_MOYCE: &str = include_str!("martin_moyce_1952.csv");

/// The Martin & Moyce points with T ≤ `t_max`.
pub fn martin_moyce(t_max: Real) -> Vec<(Real, Real)> {
    MARTIN_MOYCE
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| {
            let (t, z) = l.split_once(',')?;
            Some((t.trim().parse().ok()?, z.trim().parse().ok()?))
        })
        .filter(|&(t, _)| t <= t_max)
        .collect()
}

/// `dam_break`: the front (largest x of the fluid, from the left wall) against Martin & Moyce at
/// each of their points with T ≤ 3; the largest relative error, and the density deviation.
pub fn dam_break(
    scene: &Scene,
    solver: &mut Solver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<(), StepError> {
    let g = gravity(scene);
    let (x0, a) = match scene.region.first() {
        Some(Region::Rectangle { min, max }) => (min[0], max[0] - min[0]),
        _ => (0.0, 1.0),
    };
    let scale = (2.0 * g / a).sqrt();
    let mut worst: Real = 0.0;
    let mut max_dev: Real = 0.0;
    let points = martin_moyce(3.0);
    let t_last = points.last().map_or(0.0, |p| p.0) / scale;
    for (k, &(t_ref, z_ref)) in points.iter().enumerate() {
        let t = t_ref / scale;
        solver.advance_to(t, |s| progress(s, t_last))?;
        let front = solver
            .particles()
            .pos
            .iter()
            .map(|p| p.x)
            .fold(Real::NEG_INFINITY, Real::max);
        let z = (front - x0) / a;
        let err = (z - z_ref).abs() / z_ref;
        worst = worst.max(err);
        metrics.insert(format!("front_z_at_point_{k}"), z);
        max_dev = max_dev.max(solver.diagnostics().max_density_deviation);
    }
    metrics.insert("front_max_rel_error".into(), worst);
    // Past the experiment's last point, on to the scene's end if it is later (the impact on the
    // far wall, the run-up and the plunging jet: `--set time.end=...`); the run must stay within
    // the guards, and its density deviation counts.
    let end = scene.time.end;
    if end > solver.time() {
        solver.advance_to(end, |s| progress(s, end))?;
        max_dev = max_dev.max(solver.diagnostics().max_density_deviation);
    }
    metrics.insert("max_density_deviation".into(), max_dev);
    Ok(())
}

/// Ghia, Ghia & Shin 1982 centre-line velocities: a copy of
/// `../shared/reference/ghia_1982_cavity.csv`, embedded (line, coordinate, Re 100, Re 1000).
const GHIA: &str = include_str!("ghia_1982_cavity.csv");

fn ghia(re: Real) -> Vec<(bool, Real, Real)> {
    let col = if re > 500.0 { 3 } else { 2 };
    GHIA.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("line"))
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let coord = f.get(1)?.parse().ok()?;
            let value = f.get(col)?.parse().ok()?;
            Some((f.first()? == &"u_vs_y", coord, value))
        })
        .collect()
}

/// `cavity`: u on the vertical and v on the horizontal centre line against Ghia et al., averaged
/// over the last tenth of the run (steady state), in lid-speed units.
pub fn cavity(
    scene: &Scene,
    solver: &mut Solver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<(), StepError> {
    let end = scene.time.end;
    let lid = scene
        .body
        .iter()
        .map(|b| b.surface_velocity[0])
        .fold(0.0, |a: Real, b| if b.abs() > a.abs() { b } else { a });
    let w = walls_of(scene);
    let side = w.max.x - w.min.x;
    let re = lid.abs() * side / scene.fluid.viscosity;
    let points = ghia(re);
    let at = |(u_line, c, _): &(bool, Real, Real)| {
        if *u_line {
            w.min + Vector::new(0.5 * side, c * side)
        } else {
            w.min + Vector::new(c * side, 0.5 * side)
        }
    };
    let samples = 100;
    let mut sums = vec![0.0; points.len()];
    let (mut k, mut count) = (0usize, 0usize);
    run_sampled(solver, end, samples, progress, |s| {
        k += 1;
        if k > samples - samples / 10 {
            count += 1;
            for (sum, pt) in sums.iter_mut().zip(&points) {
                let u = velocity_probe(scene, s, at(pt));
                *sum += if pt.0 { u.x } else { u.y } / lid;
            }
        }
    })?;
    let (mut eu, mut ev): (Real, Real) = (0.0, 0.0);
    for (sum, (u_line, _, reference)) in sums.iter().zip(&points) {
        let err = (sum / count.max(1) as Real - reference).abs();
        if *u_line {
            eu = eu.max(err);
        } else {
            ev = ev.max(err);
        }
    }
    metrics.insert("reynolds_number".into(), re);
    metrics.insert("u_centerline_max_abs_error".into(), eu);
    metrics.insert("v_centerline_max_abs_error".into(), ev);
    metrics.insert(
        "max_density_deviation".into(),
        solver.diagnostics().max_density_deviation,
    );
    Ok(())
}

/// The still level of a tank's water from its volume: each particle stands for the area m_i/ρ_i
/// spread over the Δx-wide strip [x_i − Δx/2, x_i + Δx/2], the bands `[a, b]` (world x) take the
/// part of each strip that lies within them, and the level is the tank's bottom plus that volume
/// over the bands' total width. On a lattice the strips tile the line, so a band of any width
/// holds exactly its share of the water, and a particle that drifts across a band's edge moves its
/// volume across gradually rather than all at once. The highest particle of each Δx-wide column
/// (+ Δx/2), the former measure, read a column low by Δx wherever the shifting had moved its top
/// particle sideways into the next one, and never high; whole particles counted by their centres
/// move the level by Δx²/width each time one crosses an edge (docs/validation-studies.md,
/// "Bodies at an angle"). Returns NaN where the bands hold no width.
fn volume_level(
    bands: &[(Real, Real)],
    dx: Real,
    bottom: Real,
    pos: &[Vector],
    mass: &[Real],
    rho: &[Real],
) -> Real {
    let width: Real = bands.iter().map(|&(a, b)| (b - a).max(0.0)).sum();
    if width <= 0.0 {
        return Real::NAN;
    }
    let half = 0.5 * dx;
    let volume: Real = pos
        .iter()
        .zip(mass.iter().zip(rho))
        .map(|(x, (m, r))| {
            let inside: Real = bands
                .iter()
                .map(|&(a, b)| ((x.x + half).min(b) - (x.x - half).max(a)).max(0.0))
                .sum();
            inside / dx * m / r
        })
        .sum();
    bottom + volume / width
}

/// The area of the convex polygon `outline` (in order, first point repeated last, as
/// [`Shape::outline`] gives it) below the line y = `level`: the polygon clipped to the
/// half-plane (Sutherland–Hodgman, one plane), then its area ([`polygon_area`]).
fn area_below(outline: &[Vector], level: Real) -> Real {
    let mut clipped: Vec<Vector> = Vec::with_capacity(outline.len() + 2);
    for edge in outline.windows(2) {
        let (p, q) = (edge[0], edge[1]);
        let (p_in, q_in) = (p.y <= level, q.y <= level);
        if p_in {
            clipped.push(p);
        }
        if p_in != q_in {
            let t = (level - p.y) / (q.y - p.y);
            clipped.push(p + (q - p) * t);
        }
    }
    polygon_area(&clipped)
}

/// `floating_body`: the draft, the box's area below the free-surface level far from it
/// (`volume_level`) over its width (the level less the bottom when upright; at a tilt, the flat
/// draft of the same displaced area), averaged over the last fifth of the run, against
/// Archimedes' ρ_s/ρ_f · height; that level (`free_surface_level`); the mean tilt from upright
/// over that time, |θ − π round(θ/π)| (rad: a box released at an angle with its rotation free
/// must come back); and the largest body speed.
pub fn floating_body(
    scene: &Scene,
    solver: &mut Solver,
    progress: &mut (impl FnMut(&Solver, Real) + Send),
    metrics: &mut Metrics,
) -> Result<(), StepError> {
    let end = scene.time.end;
    let Some((k_body, decl)) = scene
        .body
        .iter()
        .enumerate()
        .find(|(_, b)| matches!(b.shape, ShapeDecl::Box { .. }))
    else {
        return Ok(());
    };
    let (width, height) = match decl.shape {
        ShapeDecl::Box { width, height } => (width, height),
        _ => (1.0, 1.0),
    };
    let exact = decl.density.unwrap_or(0.0) / scene.fluid.density * height;
    let w = walls_of(scene);
    let dx = scene.dx();
    let reach = 4.0 * dx;
    let samples = 100;
    let (mut k, mut count, mut draft_sum, mut max_speed) = (0usize, 0usize, 0.0, 0.0f64);
    let (mut tilt_sum, mut level_sum) = (0.0, 0.0);
    let body_outline = Shape::Box {
        half: Vector::new(0.5 * width, 0.5 * height),
    }
    .outline(dx);
    let mut outline: Vec<Vector> = Vec::with_capacity(body_outline.len());
    run_sampled(solver, end, samples, progress, |s| {
        k += 1;
        let Some(b) = s.boundary() else { return };
        let st = b.solids[k_body].state;
        max_speed = max_speed.max(st.vel.norm());
        if k > samples - samples / 5 {
            // The box turned by θ reaches ½(w |cos θ| + h |sin θ|) sideways from its centre.
            let (sin, cos) = st.angle.sin_cos();
            let half_x = 0.5 * (width * cos.abs() + height * sin.abs());
            // Free-surface level from the water's volume (`volume_level`): the depth of the
            // fluid in the bands between the tank walls and the body (2h clear of both) is its
            // volume Σ m/ρ over their width.
            let (left, right) = (st.pos.x - half_x, st.pos.x + half_x);
            let bands = [
                (w.min.x + reach, left - reach),
                (right + reach, w.max.x - reach),
            ];
            let p = s.particles();
            let level = volume_level(&bands, dx, w.min.y, &p.pos, &p.mass, &p.rho);
            // Archimedes' draft at any angle: the box's area below the level over its width
            // (level − bottom when upright).
            let rot = Rotation::new(st.angle);
            outline.clear();
            outline.extend(body_outline.iter().map(|&v| st.pos + rot.apply(v)));
            draft_sum += area_below(&outline, level) / width;
            level_sum += level;
            // Upright: the long side level, θ a multiple of π.
            tilt_sum += (st.angle - PI * (st.angle / PI).round()).abs();
            count += 1;
        }
    })?;
    let n = count.max(1) as Real;
    let draft = draft_sum / n;
    metrics.insert("draft_exact".into(), exact);
    metrics.insert("draft_sph".into(), draft);
    metrics.insert("draft_rel_error".into(), (draft - exact).abs() / exact);
    metrics.insert("mean_tilt".into(), tilt_sum / n);
    metrics.insert("free_surface_level".into(), level_sum / n);
    metrics.insert("max_body_speed".into(), max_speed);
    metrics.insert(
        "max_density_deviation".into(),
        solver.diagnostics().max_density_deviation,
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Water of depth 1.5 on a lattice of spacing 0.05, each particle of area Δx² (m/ρ).
    fn column_of_water() -> (Vec<Vector>, Vec<Real>, Vec<Real>) {
        let dx = 0.05;
        let pos: Vec<Vector> = (0..80)
            .flat_map(|i| {
                (0..30).map(move |k| Vector::new((i as Real + 0.5) * dx, (k as Real + 0.5) * dx))
            })
            .collect();
        let rho: Vec<Real> = pos.iter().map(|p| 1000.0 + 10.0 * (1.5 - p.y)).collect();
        let mass = rho.iter().map(|r| r * dx * dx).collect();
        (pos, mass, rho)
    }

    /// The volume level reads the depth exactly with band edges off the lattice's cell edges, and
    /// moves by a fraction of Δx²/width, not by a whole one, when a top particle drifts a third of
    /// Δx across a band's edge.
    #[test]
    fn the_volume_level_is_the_water_depth_wherever_the_bands_end() {
        let dx = 0.05;
        let (mut pos, mass, rho) = column_of_water();
        let bands = [(0.213, 1.301), (2.517, 3.8)];
        let level = volume_level(&bands, dx, 0.0, &pos, &mass, &rho);
        assert!((level - 1.5).abs() < 1e-12, "{level}");
        // The top particle of the column at x = 0.225, whose strip [0.2, 0.25] the first band
        // (from 0.213) cuts, drifts left by Δx/3: a third of its area leaves the band.
        let top = pos
            .iter()
            .position(|p| (p.x - 0.225).abs() < 1e-9 && (p.y - 1.475).abs() < 1e-9)
            .unwrap();
        pos[top].x -= dx / 3.0;
        let moved = volume_level(&bands, dx, 0.0, &pos, &mass, &rho);
        let whole = dx * dx / (bands[0].1 - bands[0].0 + bands[1].1 - bands[1].0);
        let change = (moved - level).abs();
        assert!(
            change > 0.0 && change < 0.5 * whole,
            "{change} against {whole}"
        );
        assert!(volume_level(&[(1.0, 1.0)], dx, 0.0, &pos, &mass, &rho).is_nan());
    }

    /// The box's area below the level is width × (level − bottom) upright, the same when it is
    /// turned by π, and for a box turned by 30° about a centre on the level half its area.
    #[test]
    fn the_area_below_the_level_is_archimedes_draft_times_the_width() {
        let c = Vector::new(2.0, 1.6);
        let placed = |angle: Real| -> Vec<Vector> {
            let rot = Rotation::new(angle);
            Shape::Box {
                half: Vector::new(0.5, 0.25),
            }
            .outline(0.05)
            .into_iter()
            .map(|v| c + rot.apply(v))
            .collect()
        };
        let upright = placed(0.0);
        assert!((area_below(&upright, 1.5) - 0.15).abs() < 1e-12);
        assert!((area_below(&placed(PI), 1.5) - 0.15).abs() < 1e-12);
        assert!(area_below(&upright, 1.0).abs() < 1e-12);
        assert!((area_below(&upright, 2.0) - 0.5).abs() < 1e-12);
        assert!((area_below(&placed(PI / 6.0), 1.6) - 0.25).abs() < 1e-12);
    }
}
