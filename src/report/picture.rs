//! Pictures of a flow: the SPH vorticity ω_i = Σ_j ∇_i W_ij × (u_j − u_i) V_j, rasterised by a
//! Shepard average onto pixels and drawn with `plotters`: a diverging colour map with its colour
//! bar, axes in body lengths, the time, the solids as their true outlines
//! ([`crate::solver::Boundary::outline`]) and, for a swimmer, its swimming direction. One frame is
//! an RGB buffer ([`vorticity_rgb`]): a PNG for `swim --png`, a frame of `swim --gif`, or what the
//! co-simulation service's `Render` returns.

use plotters::prelude::*;

use super::plots::{fonts_ready, png, FONT};
use crate::math::{Real, Vector};
use crate::scene::{Scene, ShapeDecl};
use crate::solver::Solver;
use crate::sph::neighbors::SearchBox;

/// The diverging colour map (ColorBrewer's RdBu, reversed: blue for clockwise, negative ω; red
/// for counter-clockwise), its anchors evenly spaced over [−1, 1].
const RDBU: [[u8; 3]; 11] = [
    [5, 48, 97],
    [33, 102, 172],
    [67, 147, 195],
    [146, 197, 222],
    [209, 229, 240],
    [247, 247, 247],
    [253, 219, 199],
    [244, 165, 130],
    [214, 96, 77],
    [178, 24, 43],
    [103, 0, 31],
];

/// The colour of v ∈ [−1, 1] (clamped) on [`RDBU`], linearly between anchors.
pub fn diverging(v: Real) -> [u8; 3] {
    let x = (v.clamp(-1.0, 1.0) + 1.0) * 0.5 * (RDBU.len() - 1) as Real;
    let k = (x.floor() as usize).min(RDBU.len() - 2);
    let f = x - k as Real;
    let (a, b) = (RDBU[k], RDBU[k + 1]);
    std::array::from_fn(|c| (a[c] as Real + f * (b[c] as Real - a[c] as Real)).round() as u8)
}

/// Where a vorticity frame looks and what it says.
#[derive(Debug, Clone)]
pub struct View {
    /// Lower corner of the window (world).
    pub min: Vector,
    /// Upper corner of the window (world).
    pub max: Vector,
    /// The axes' unit: coordinates are drawn as x/`length` (a body length).
    pub length: Real,
    /// ω at the ends of the colour map (1/s); |ω| beyond it saturates.
    pub scale: Real,
    /// Drawn above the field (the time is appended).
    pub title: String,
}

impl View {
    /// A window `half` either side of `centre`, its colour scale the 99th percentile of |ω|.
    pub fn around(centre: Vector, half: Vector, length: Real, omega: &[Real], title: &str) -> Self {
        let mut mags: Vec<Real> = omega
            .iter()
            .map(|w| w.abs())
            .filter(|w| w.is_finite())
            .collect();
        mags.sort_by(|a, b| a.total_cmp(b));
        let scale = mags
            .get(mags.len() * 99 / 100)
            .copied()
            .unwrap_or(1.0)
            .max(1e-12);
        View {
            min: centre - half,
            max: centre + half,
            length,
            scale,
            title: title.to_string(),
        }
    }
}

/// The window a picture of `scene` shows by default, as (centre, half-size, length unit): 3 L ×
/// 1.5 L around the first undulating body (L its chord; its centre wrapped into a periodic box),
/// else the whole domain in units of the scene's reference length.
pub fn default_window(scene: &Scene, solver: &Solver) -> (Vector, Vector, Real) {
    let swimmer = scene
        .body
        .iter()
        .enumerate()
        .find_map(|(k, b)| match b.shape {
            ShapeDecl::Naca { chord, .. } if b.undulation.is_some() => Some((k, chord)),
            _ => None,
        });
    let d = &scene.domain;
    if let (Some((k, length)), Some(b)) = (swimmer, solver.boundary()) {
        if let Some(s) = b.solids.get(k) {
            let mut c = s.state.pos;
            for a in 0..2 {
                if d.periodic[a] {
                    let len = d.max[a] - d.min[a];
                    c[a] = d.min[a] + (c[a] - d.min[a]).rem_euclid(len);
                }
            }
            return (c, Vector::new(1.5 * length, 0.75 * length), length);
        }
    }
    let (lo, hi) = (
        Vector::new(d.min[0], d.min[1]),
        Vector::new(d.max[0], d.max[1]),
    );
    (
        0.5 * (lo + hi),
        0.5 * (hi - lo),
        scene.resolution.reference_length,
    )
}

const MARGIN_TOP: u32 = 34;
const MARGIN: u32 = 8;
const X_LABELS: u32 = 40;
const Y_LABELS: u32 = 52;
const COLOUR_BAR: u32 = 96;

/// The frame's size at `width` pixels across: the field keeps the window's aspect ratio.
pub fn frame_size(view: &View, width: usize) -> (usize, usize) {
    let field_w = (width as u32)
        .saturating_sub(COLOUR_BAR + Y_LABELS + 2 * MARGIN)
        .max(16);
    let aspect = (view.max.y - view.min.y) / (view.max.x - view.min.x).max(Real::MIN_POSITIVE);
    let field_h = ((field_w as Real * aspect).round() as u32).max(16);
    (
        width.max((field_w + COLOUR_BAR + Y_LABELS + 2 * MARGIN) as usize),
        (MARGIN_TOP + field_h + X_LABELS + MARGIN) as usize,
    )
}

/// The vorticity frame as RGB rows, top to bottom, of [`frame_size`]`(view, width)`.
pub fn vorticity_rgb(solver: &Solver, omega: &[Real], view: &View, width: usize) -> Vec<u8> {
    vorticity_rgb_levels(&[(solver, omega)], &|_| 0, view, width)
}

/// [`vorticity_rgb`] of a refined scene: `levels` holds each level's solver and the vorticity
/// of its particles, the finest first; each pixel shows the level `level_at` names for its
/// point (the finest level wanted there: its particles, companions included, cover it with a
/// full support). The solids are drawn from the finest level.
pub fn vorticity_rgb_levels(
    levels: &[(&Solver, &[Real])],
    level_at: &dyn Fn(Vector) -> usize,
    view: &View,
    width: usize,
) -> Vec<u8> {
    let (w, h) = frame_size(view, width);
    let mut rgb = vec![255u8; 3 * w * h];
    if !levels.is_empty() {
        let root = BitMapBackend::with_buffer(&mut rgb, (w as u32, h as u32)).into_drawing_area();
        fonts_ready();
        draw_frame(&root, levels, level_at, view);
        let _ = root.present();
    }
    rgb
}

/// [`vorticity_rgb`] as PNG.
pub fn vorticity_png(solver: &Solver, omega: &[Real], view: &View, width: usize) -> Vec<u8> {
    let (w, h) = frame_size(view, width);
    png(w, h, vorticity_rgb(solver, omega, view, width))
}

fn draw_frame(
    root: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    levels: &[(&Solver, &[Real])],
    level_at: &dyn Fn(Vector) -> usize,
    view: &View,
) {
    let solver = levels[0].0;
    let (w, _) = root.dim_in_pixel();
    let (field, bar) = root.split_horizontally(w - COLOUR_BAR);
    let l = view.length;
    let chart = ChartBuilder::on(&field)
        .caption(
            format!(
                "{}   t = {:.3} s   (blue clockwise)",
                view.title,
                solver.time()
            ),
            (FONT, 16),
        )
        .margin(MARGIN)
        .margin_top(MARGIN_TOP - 24)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(
            view.min.x / l..view.max.x / l,
            view.min.y / l..view.max.y / l,
        );
    let Ok(mut chart) = chart else { return };
    // The field, pixel by pixel: the Shepard average Σ ω_i W / Σ W of the fluid within 2h; pixels
    // with no fluid near stay light grey.
    let (xs, ys) = chart.plotting_area().get_pixel_range();
    let (pw, ph) = ((xs.end - xs.start).max(1), (ys.end - ys.start).max(1));
    let grids: Vec<CellGrid> = levels
        .iter()
        .map(|(s, _)| CellGrid::new(&s.particles().pos, s.kernel().support()))
        .collect();
    for row in 0..ph {
        for col in 0..pw {
            let x = Vector::new(
                view.min.x + (col as Real + 0.5) / pw as Real * (view.max.x - view.min.x),
                view.max.y - (row as Real + 0.5) / ph as Real * (view.max.y - view.min.y),
            );
            let at = level_at(x).min(levels.len() - 1);
            let (level, omega) = levels[at];
            let grid = &grids[at];
            let p = level.particles();
            let kernel = level.kernel();
            let box_ = level.config().domain;
            let support2 = kernel.support() * kernel.support();
            let (mut num, mut den) = (0.0, 0.0);
            grid.for_near_periodic(&p.pos, x, &box_, kernel.support(), |i, d| {
                let r2 = d.norm_squared();
                if r2 < support2 {
                    let wk = kernel.value(r2.sqrt());
                    num += omega[i] * wk;
                    den += wk;
                }
            });
            let [r, g, b] = if den > 0.0 {
                diverging(num / den / view.scale)
            } else {
                [225, 225, 225]
            };
            let _ = root.draw_pixel((xs.start + col, ys.start + row), &RGBColor(r, g, b));
        }
    }
    let _ = chart
        .configure_mesh()
        .disable_mesh()
        .x_label_formatter(&|v| tick_label(*v))
        .y_label_formatter(&|v| tick_label(*v))
        .x_desc("x / L")
        .y_desc("y / L")
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .draw();
    // The solids: closed outlines filled grey, walls as thick lines; in a periodic box each moved
    // by whole periods to its image nearest the window's centre (a swimmer's state is unwrapped).
    let domain = solver.config().domain;
    let centre = 0.5 * (view.min + view.max);
    if let Some(b) = solver.boundary() {
        for k in 0..b.solids.len() {
            let st = &b.solids[k].state;
            let shift = Vector::from_fn(|a, _| {
                let len = domain.max[a] - domain.min[a];
                if domain.periodic[a] && len > 0.0 {
                    len * ((centre[a] - st.pos[a]) / len).round()
                } else {
                    0.0
                }
            });
            for line in b.outline(k) {
                let pts: Vec<(Real, Real)> = line
                    .iter()
                    .map(|(x, _)| ((x.x + shift.x) / l, (x.y + shift.y) / l))
                    .collect();
                let closed =
                    line.len() > 2 && line.first().map(|f| f.0) == line.last().map(|e| e.0);
                if closed {
                    let _ = chart.draw_series(std::iter::once(Polygon::new(
                        pts.clone(),
                        RGBColor(150, 150, 150).filled(),
                    )));
                }
                let _ = chart.draw_series(std::iter::once(PathElement::new(
                    pts,
                    BLACK.stroke_width(if closed { 1 } else { 3 }),
                )));
            }
            // A swimmer's direction: an arrow from its centre along its heading.
            if let Some(Some(d)) = b.deform.get(k) {
                let head = d.heading(st.angle);
                // Ahead of the head (the centre of mass is about 0.42 L behind it).
                let from = st.pos + shift + head * 0.62 * l;
                let to = st.pos + shift + head * 0.9 * l;
                let side = Vector::new(-head.y, head.x) * 0.04 * l;
                let back = to - head * 0.07 * l;
                let tip = |v: Vector| (v.x / l, v.y / l);
                let _ = chart.draw_series([
                    PathElement::new(vec![tip(from), tip(to)], BLACK.stroke_width(2)),
                    PathElement::new(
                        vec![tip(back + side), tip(to), tip(back - side)],
                        BLACK.stroke_width(2),
                    ),
                ]);
                let label = to + Vector::new(0.0, 0.06 * l);
                let _ = chart.draw_series(std::iter::once(Text::new(
                    "swimming",
                    tip(label - head * 0.25 * l),
                    (FONT, 12).into_font().color(&BLACK),
                )));
            }
        }
    }
    draw_colour_bar(&bar, view.scale);
}

/// A tick's text: three significant digits, no "-0".
fn tick_label(v: Real) -> String {
    if v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let digits = (2 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
    let mut text = format!("{v:.digits$}");
    if text.contains('.') {
        text = text.trim_end_matches('0').trim_end_matches('.').to_string();
    }
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        "0".into()
    } else {
        text
    }
}

/// The colour bar: the map from −scale (bottom) to +scale (top), with its ticks, labelled ω (1/s).
fn draw_colour_bar(area: &DrawingArea<BitMapBackend, plotters::coord::Shift>, scale: Real) {
    let chart = ChartBuilder::on(area)
        .margin_top(MARGIN_TOP)
        .margin_bottom(X_LABELS + MARGIN)
        .margin_right(46)
        .y_label_area_size(0)
        .right_y_label_area_size(44)
        .caption("ω (1/s)", (FONT, 13))
        .build_cartesian_2d(0.0..1.0, -scale..scale);
    let Ok(mut chart) = chart else { return };
    let n = 128;
    let _ = chart.draw_series((0..n).map(|k| {
        let a = -scale + 2.0 * scale * k as Real / n as Real;
        let b = -scale + 2.0 * scale * (k + 1) as Real / n as Real;
        let [r, g, bl] = diverging(0.5 * (a + b) / scale);
        Rectangle::new([(0.0, a), (1.0, b)], RGBColor(r, g, bl).filled())
    }));
    let _ = chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(5)
        .y_label_formatter(&|v| tick_label(*v))
        .label_style((FONT, 11))
        .draw();
}

/// The vorticity of every fluid particle: ω_i = Σ_j ∇_i W_ij × (u_j − u_i) V_j over fluid
/// neighbours within the support, their periodic images included (a brute-force cell search; for
/// pictures and output, not for the hot loop).
pub fn vorticity(solver: &Solver) -> Vec<Real> {
    vorticity_of(solver, &solver.particles().vel)
}

/// [`vorticity`] of another velocity field `vel` on the same particles (an exact field sampled at
/// their positions: what the operator itself makes of it).
pub fn vorticity_of(solver: &Solver, vel: &[Vector]) -> Vec<Real> {
    let p = solver.particles();
    let kernel = solver.kernel();
    let r = kernel.support();
    let box_ = solver.config().domain;
    let grid = CellGrid::new(&p.pos, r);
    let n = p.len();
    (0..n)
        .map(|i| {
            let mut w = 0.0;
            grid.for_near_periodic(&p.pos, p.pos[i], &box_, r, |j, d| {
                let r2 = d.norm_squared();
                if j != i && r2 < r * r {
                    // ∇_i W_ij = (r_j − r_i)(−W'/r) = d · neg_derivative_over_r.
                    let g = d * kernel.neg_derivative_over_r(r2.sqrt());
                    let du = vel[j] - vel[i];
                    w += (g.x * du.y - g.y * du.x) * p.mass[j] / p.rho[j];
                }
            });
            w
        })
        .collect()
}

/// A uniform grid of cells of size `cell` over a point set.
struct CellGrid {
    min: Vector,
    cell: Real,
    dims: (usize, usize),
    start: Vec<usize>,
    items: Vec<usize>,
}

impl CellGrid {
    fn new(pos: &[Vector], cell: Real) -> Self {
        let mut min = Vector::new(Real::INFINITY, Real::INFINITY);
        let mut max = -min;
        for x in pos {
            min = min.inf(x);
            max = max.sup(x);
        }
        if pos.is_empty() {
            min = Vector::zeros();
            max = Vector::zeros();
        }
        let nx = (((max.x - min.x) / cell).floor() as usize + 1).max(1);
        let ny = (((max.y - min.y) / cell).floor() as usize + 1).max(1);
        let index = |x: &Vector| {
            let i = (((x.x - min.x) / cell) as usize).min(nx - 1);
            let j = (((x.y - min.y) / cell) as usize).min(ny - 1);
            j * nx + i
        };
        let mut count = vec![0usize; nx * ny + 1];
        for x in pos {
            count[index(x) + 1] += 1;
        }
        for k in 1..count.len() {
            count[k] += count[k - 1];
        }
        let mut fill = count.clone();
        let mut items = vec![0usize; pos.len()];
        for (k, x) in pos.iter().enumerate() {
            let c = index(x);
            items[fill[c]] = k;
            fill[c] += 1;
        }
        CellGrid {
            min,
            cell,
            dims: (nx, ny),
            start: count,
            items,
        }
    }

    /// Calls `f(k, pos[k] − x)` for the points near `x` (within the 3 × 3 cells around it) and,
    /// along the box's periodic axes, for their images: `x` is wrapped into the box and, within
    /// `reach` of a periodic edge, also looked up one period across it; the displacement is the
    /// image's.
    fn for_near_periodic(
        &self,
        pos: &[Vector],
        x: Vector,
        domain: &SearchBox,
        reach: Real,
        mut f: impl FnMut(usize, Vector),
    ) {
        let mut x = x;
        let mut shifts: [Vec<Real>; 2] = [vec![0.0], vec![0.0]];
        for a in 0..2 {
            let (lo, hi) = (domain.min[a], domain.max[a]);
            let len = hi - lo;
            if domain.periodic[a] && len > 0.0 {
                x[a] = lo + (x[a] - lo).rem_euclid(len);
                if x[a] - lo < reach {
                    shifts[a].push(len);
                }
                if hi - x[a] < reach {
                    shifts[a].push(-len);
                }
            }
        }
        for &sx in &shifts[0] {
            for &sy in &shifts[1] {
                let q = x + Vector::new(sx, sy);
                self.for_near(q, |k| f(k, pos[k] - q));
            }
        }
    }

    fn for_near(&self, x: Vector, mut f: impl FnMut(usize)) {
        let (nx, ny) = self.dims;
        let ci = ((x.x - self.min.x) / self.cell).floor() as i64;
        let cj = ((x.y - self.min.y) / self.cell).floor() as i64;
        for j in (cj - 1).max(0)..=(cj + 1).min(ny as i64 - 1) {
            for i in (ci - 1).max(0)..=(ci + 1).min(nx as i64 - 1) {
                let c = j as usize * nx + i as usize;
                for &k in &self.items[self.start[c]..self.start[c + 1]] {
                    f(k);
                }
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The Taylor–Green field's vorticity 4π U cos 2πx cos 2πy at every particle, the ones next
    /// to the periodic edges included (their neighbours across the edge are images).
    #[test]
    fn periodic_images_give_the_vorticity_at_the_edges() {
        let scene =
            crate::scene::Scene::load("taylor_green", &["resolution.particles=40".to_string()])
                .unwrap();
        let solver = Solver::new(scene.solver_config(), scene.particles()).unwrap();
        let w = vorticity(&solver);
        let p = solver.particles();
        let peak = 4.0 * crate::math::PI;
        let mut edge = 0;
        for (x, w) in p.pos.iter().zip(&w) {
            let exact =
                peak * (2.0 * crate::math::PI * x.x).cos() * (2.0 * crate::math::PI * x.y).cos();
            assert!((w - exact).abs() < 0.03 * peak, "{w} vs {exact} at {x:?}");
            edge += usize::from(x.x < 0.05 || x.y > 0.95);
        }
        assert!(edge > 100);
    }

    #[test]
    fn solid_body_rotation_has_vorticity_two_omega() {
        let scene =
            crate::scene::Scene::load("taylor_green", &["resolution.particles=24".to_string()])
                .unwrap();
        let mut particles = scene.particles();
        for (x, u) in particles.pos.iter().zip(particles.vel.iter_mut()) {
            let d = x - Vector::new(0.5, 0.5);
            *u = Vector::new(-d.y, d.x) * 3.0;
        }
        let solver = Solver::new(scene.solver_config(), particles).unwrap();
        let w = vorticity(&solver);
        // Away from the box edges (the periodic images are not searched) ω = 2 × 3.
        let p = solver.particles();
        for (x, w) in p.pos.iter().zip(&w) {
            if (x - Vector::new(0.5, 0.5)).norm() < 0.2 {
                assert!((w - 6.0).abs() < 0.1, "{w} at {x:?}");
            }
        }
    }
}
