//! `vortex_advection`: a Taylor vortex carried by a uniform stream through a periodic box, against
//! the exact solution of `scene::vortex`: the uniform-spacing reference for the peak vorticity and
//! the core circulation of a vortex carried through the box.

use std::collections::BTreeMap;

use super::picture;
use crate::math::{Real, Vector};
use crate::scene::vortex::TaylorVortex;
use crate::scene::Scene;
use crate::solver::Solver;
use crate::sph::neighbors::Metric;

/// The vortex's figures at the solver's time, against the exact ones:
///
/// - the centre: the centroid of the core's vorticity (the sign of ω_c) inside r < √2 s, the
///   window centred on the exact centre c₀ + U t and then twice on the estimate
///   (`center_error_over_dx`, its distance from the exact one in particle spacings; no such
///   vorticity there is an error: the vortex is lost);
/// - the peak vorticity: the particles' ω_i = Σ_j ∇_i W_ij × (u_j − u_i) V_j, Shepard-interpolated
///   at that centre, ω(c) = Σ_j W_j V_j ω_j / Σ_j W_j V_j (the probe rule), against ω_c(t);
/// - the core circulation Σ_i ω_i V_i over r < √2 s about that centre, against 2π ω_c s²/e (ω
///   vanishes on that circle, so cutting the sum there errs at second order in Δx);
/// - the L1 error of the velocity relative to the swirl, Σ |u_i − u(x_i)| / Σ |u(x_i) − U|.
///
/// The particle vorticity smooths over the kernel support (and the Shepard sum again), which
/// lowers the peak and moves vorticity across r = √2 s, both by O((h/s)²).
/// `peak_vorticity_measured_exact` and `core_circulation_measured_exact` are the same operators
/// applied to the exact velocity at the particles' positions: what the measurement gives the exact
/// flow, read at the same (measured) centre; the `_rel_error_measured` figures are the errors
/// against them (the method's own share). `pressure_noise` is the RMS of the pressure error
/// p_i − p(x_i) (less its mean, the weakly compressible pressure's free constant) over the
/// particles farther than 4 s from the exact centre, over ρ U²: the acoustic noise in the box.
pub fn metrics(
    scene: &Scene,
    vortex: &TaylorVortex,
    solver: &Solver,
    metrics: &mut BTreeMap<String, Real>,
) -> Result<(), String> {
    let t = solver.time();
    let p = solver.particles();
    let m = &vortex.metric;
    let omega = picture::vorticity(solver);
    let exact_vel: Vec<Vector> = p
        .pos
        .iter()
        .map(|x| vortex.state(*x, t, scene.fluid.density).0)
        .collect();
    let omega_exact = picture::vorticity_of(solver, &exact_vel);
    let volume = |i: usize| p.mass[i] / p.rho[i];
    let exact_center = vortex.center_at(t);
    let core = 2f64.sqrt() * vortex.core_radius_at(t);

    // The centroid of the core's vorticity (of the sign of ω_c) inside r < √2 s, the window
    // centred on the exact centre first and then twice on the estimate.
    let sign = vortex.peak_vorticity.signum();
    let mut center = exact_center;
    for _ in 0..3 {
        let (mut moment, mut weight) = (Vector::zeros(), 0.0);
        for (i, x) in p.pos.iter().enumerate() {
            let d = m.delta(*x, center);
            let w = sign * omega[i] * volume(i);
            if d.norm() < core && w > 0.0 {
                moment += d * w;
                weight += w;
            }
        }
        if weight <= 0.0 {
            return Err(format!(
                "vortex_advection: no vorticity of the vortex's sign within r < {core:.4} of \
                 ({:.4}, {:.4}) at t = {t:.4}: the vortex is lost",
                center.x, center.y
            ));
        }
        center = m.wrap(center + moment / weight);
    }

    let kernel = solver.kernel();
    let (mut circulation, mut circulation_measured_exact) = (0.0, 0.0);
    let (mut w_sum, mut w_omega, mut w_exact) = (0.0, 0.0, 0.0);
    let (mut error, mut swirl) = (0.0, 0.0);
    for (i, x) in p.pos.iter().enumerate() {
        let r = m.delta(*x, center).norm();
        if r < core {
            circulation += omega[i] * volume(i);
            circulation_measured_exact += omega_exact[i] * volume(i);
        }
        let w = kernel.value(r) * volume(i);
        w_sum += w;
        w_omega += w * omega[i];
        w_exact += w * omega_exact[i];
        let u = exact_vel[i];
        error += (p.vel[i] - u).norm();
        swirl += (u - vortex.stream).norm();
    }
    let shepard = |sum: Real| if w_sum > 0.0 { sum / w_sum } else { 0.0 };
    // The pressure noise away from the vortex (beyond 4 s of its exact centre, where its own
    // pressure is below 10⁻⁶ of its peak): the RMS of p_i − p(x_i) less its mean, over ρ U².
    let (rho, fluid) = (scene.fluid.density, solver.config().fluid);
    let away = 4.0 * vortex.core_radius_at(t);
    let errors: Vec<Real> = p
        .pos
        .iter()
        .zip(&p.rho)
        .filter(|(x, _)| m.delta(**x, exact_center).norm() >= away)
        .map(|(x, &r)| crate::sph::eos::pressure(&fluid, r) - vortex.state(*x, t, rho).1)
        .collect();
    let noise = if errors.is_empty() {
        Real::NAN
    } else {
        let mean = errors.iter().sum::<Real>() / errors.len() as Real;
        let var = errors.iter().map(|e| (e - mean).powi(2)).sum::<Real>() / errors.len() as Real;
        var.sqrt() / (rho * scene.fluid.reference_velocity.powi(2))
    };
    let (peak, peak_measured_exact) = (shepard(w_omega), shepard(w_exact));
    let peak_exact = vortex.peak_vorticity_at(t);
    let circulation_exact = vortex.core_circulation_at(t);
    let rel = |a: Real, b: Real| (a - b).abs() / b.abs();
    for (k, v) in [
        ("peak_vorticity_sph", peak),
        ("peak_vorticity_exact", peak_exact),
        ("peak_vorticity_rel_error", rel(peak, peak_exact)),
        ("peak_vorticity_measured_exact", peak_measured_exact),
        (
            "peak_vorticity_rel_error_measured",
            rel(peak, peak_measured_exact),
        ),
        ("core_circulation_sph", circulation),
        ("core_circulation_exact", circulation_exact),
        (
            "core_circulation_rel_error",
            rel(circulation, circulation_exact),
        ),
        (
            "core_circulation_measured_exact",
            circulation_measured_exact,
        ),
        (
            "core_circulation_rel_error_measured",
            rel(circulation, circulation_measured_exact),
        ),
        (
            "center_error_over_dx",
            m.delta(center, exact_center).norm() / scene.dx(),
        ),
        (
            "l1_velocity_rel_error",
            error / swirl.max(Real::MIN_POSITIVE),
        ),
        (
            "max_density_deviation",
            solver.diagnostics().max_density_deviation,
        ),
        ("pressure_noise", noise),
    ] {
        metrics.insert(k.into(), v);
    }
    Ok(())
}

/// The pressure noise at a refinement interface: every owner's pressure error
/// e_i = p_i − p(x_i) − ē against the exact vortex's gauge pressure (p_i from the equation of
/// state of the particle's level, spec §2; ē the volume-weighted mean of p_i − p(x_i) over all
/// owners, the weakly compressible pressure's free constant), over ρ U² (U the scene's reference
/// velocity), binned by the signed distance d = dist(x_i, R_0) to the finest level's region in
/// coarse spacings Δx_1 (negative inside; a figure whose band holds no owner is left out). Only owners farther than 4 s(t) from the vortex's exact
/// centre are measured (its pressure there is below 10⁻⁶ of its peak), so that what is measured is
/// the noise the levels and their interface make, not the vortex's own discretisation error. Writes
/// `interface_pressure_noise` (the RMS of e over |d| < 2h_1, the coarse support either side of
/// the interface), `bulk_pressure_noise` (over |d| > 4h_1) and their ratio
/// `interface_pressure_noise_ratio`, and returns the plot: the RMS per bin against d.
pub fn interface_pressure(
    scene: &Scene,
    vortex: &TaylorVortex,
    refined: &crate::solver::refined::RefinedSolver,
    metrics: &mut BTreeMap<String, Real>,
) -> Vec<u8> {
    let t = refined.time();
    let rho = scene.fluid.density;
    let scale = rho * scene.fluid.reference_velocity * scene.fluid.reference_velocity;
    let dx1 = refined.levels()[1].config().fluid.dx;
    let h1 = refined.levels()[1].config().fluid.h;
    let centre = vortex.center_at(t);
    let away = 4.0 * vortex.core_radius_at(t);
    // (level, d / Δx_1, p_i − p(x_i), volume) of every owner away from the vortex.
    let mut samples = Vec::new();
    for (l, s) in refined.levels().iter().enumerate() {
        let p = s.particles();
        let fluid = s.config().fluid;
        let roles = refined.roles(l);
        for (i, role) in roles.iter().enumerate() {
            if *role != crate::sph::refinement::Role::Owner {
                continue;
            }
            let x = p.pos[i];
            if vortex.metric.delta(x, centre).norm() < away {
                continue;
            }
            let d = refined.map().distance_to_level(x, 0);
            let exact = vortex.state(x, t, rho).1;
            let e = crate::sph::eos::pressure(&fluid, p.rho[i]) - exact;
            samples.push((l, d, e, p.mass[i] / p.rho[i]));
        }
    }
    let (sum, volume) = samples
        .iter()
        .fold((0.0, 0.0), |(s, v), &(_, _, e, w)| (s + e * w, v + w));
    let mean = sum / volume.max(Real::MIN_POSITIVE);
    let rms = |keep: &dyn Fn(Real) -> bool| -> Real {
        let (s, n) = samples.iter().filter(|&&(_, d, _, _)| keep(d)).fold(
            (0.0, 0usize),
            |(s, n), &(_, _, e, _)| {
                let r = (e - mean) / scale;
                (s + r * r, n + 1)
            },
        );
        if n == 0 {
            Real::NAN
        } else {
            (s / n as Real).sqrt()
        }
    };
    let near = rms(&|d| d.abs() < 2.0 * h1);
    let far = rms(&|d| d.abs() > 4.0 * h1);
    // A band with no owners in it (a small domain at a coarse spacing) has no figure.
    for (k, v) in [
        ("interface_pressure_noise", near),
        ("bulk_pressure_noise", far),
        ("interface_pressure_noise_ratio", near / far),
    ] {
        if v.is_finite() {
            metrics.insert(k.into(), v);
        }
    }

    // The RMS per bin of width Δx_1/2 over |d| ≤ 12 Δx_1, each level's owners apart.
    let reach = 12.0;
    let bins = (4.0 * reach) as usize;
    let mut series = Vec::new();
    for l in 0..refined.levels().len().min(2) {
        let mut acc = vec![(0.0, 0usize); bins];
        for &(sl, d, e, _) in &samples {
            let u = d / dx1;
            if sl != l || u.abs() >= reach {
                continue;
            }
            let k = (((u + reach) * 2.0) as usize).min(bins - 1);
            let r = (e - mean) / scale;
            acc[k].0 += r * r;
            acc[k].1 += 1;
        }
        let points = acc
            .iter()
            .enumerate()
            .filter(|(_, (_, n))| *n > 0)
            .map(|(k, &(s, n))| ((k as Real + 0.5) / 2.0 - reach, (s / n as Real).sqrt()))
            .collect();
        series.push(super::plots::Series {
            label: format!(
                "level {l} owners (dx = {:.4})",
                refined.levels()[l].config().fluid.dx
            ),
            points,
        });
    }
    let top = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|v| v.is_finite())
        .fold(0.0, Real::max);
    // The axis in units of a power of ten, so that its ticks read.
    let decade = if top > 0.0 {
        Real::powi(10.0, top.log10().floor() as i32)
    } else {
        1.0
    };
    for s in &mut series {
        for p in &mut s.points {
            p.1 /= decade;
        }
    }
    let top = top / decade;
    let panel = super::plots::Panel {
        title: format!(
            "{}: pressure error by distance to the fine region, t = {t:.2} (RMS, beyond 4 s of the vortex)",
            scene.name
        ),
        x_label: "signed distance to the fine region / dx_1 (negative inside)".into(),
        y_label: format!("|p - p_exact - mean| / (rho U^2) / {decade:.0e}"),
        series,
    };
    super::plots::linear_png(
        &panel,
        (-reach, reach),
        (0.0, (1.15 * top).max(1e-12)),
        760,
        420,
    )
}
