//! Pictures of a flow: the SPH vorticity ω_i = Σ_j ∇_i W_ij × (u_j − u_i) V_j rasterised by a
//! Shepard average onto pixels, with the solids' ghosts drawn in grey, written as an 8-bit RGB PNG
//! (its zlib stream compressed by `miniz_oxide`, a pure-Rust deflate).

use crate::math::{Real, Vector};
use crate::solver::Solver;

/// CRC-32 (IEEE) of `bytes`, as PNG chunks need.
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xedb8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// An RGB image (`width` × `height`, rows top to bottom) as PNG bytes.
pub fn png_rgb(width: usize, height: usize, rgb: &[u8]) -> Vec<u8> {
    let mut raw = Vec::with_capacity(height * (3 * width + 1));
    for row in rgb.chunks(3 * width).take(height) {
        raw.push(0); // filter: none
        raw.extend_from_slice(row);
    }
    // zlib stream (header, deflate, Adler-32) at level 6.
    let z = miniz_oxide::deflate::compress_to_vec_zlib(&raw, 6);
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&(width as u32).to_be_bytes());
    ihdr.extend_from_slice(&(height as u32).to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]); // 8 bit, RGB
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &z);
    chunk(&mut out, b"IEND", &[]);
    out
}

/// A blue–white–red colour for v in [−1, 1].
fn diverging(v: Real) -> [u8; 3] {
    let v = v.clamp(-1.0, 1.0);
    let w = (255.0 * (1.0 - v.abs())) as u8;
    if v >= 0.0 {
        [255, w, w]
    } else {
        [w, w, 255]
    }
}

/// The vorticity of every fluid particle: ω_i = Σ_j ∇_i W_ij × (u_j − u_i) V_j over fluid
/// neighbours within the support (a brute-force cell search; for pictures, not for the hot loop).
pub fn vorticity(solver: &Solver) -> Vec<Real> {
    let p = solver.particles();
    let kernel = solver.kernel();
    let r = kernel.support();
    let grid = CellGrid::new(&p.pos, r);
    let n = p.len();
    (0..n)
        .map(|i| {
            let mut w = 0.0;
            grid.for_near(p.pos[i], |j| {
                let d = p.pos[j] - p.pos[i];
                let r2 = d.norm_squared();
                if j != i && r2 < r * r {
                    // ∇_i W_ij = (r_j − r_i)(−W'/r) = d · neg_derivative_over_r.
                    let g = d * kernel.neg_derivative_over_r(r2.sqrt());
                    let du = p.vel[j] - p.vel[i];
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

/// A PNG of the vorticity in the window [`min`, `max`] at `width` pixels across: each pixel the
/// Shepard average Σ ω_i W / Σ W of the fluid within 2h, colour-scaled to ±`scale` (blue clockwise,
/// red counter-clockwise), ghosts of the solids grey, no fluid black.
pub fn vorticity_png(
    solver: &Solver,
    omega: &[Real],
    min: Vector,
    max: Vector,
    width: usize,
    scale: Real,
) -> Vec<u8> {
    let p = solver.particles();
    let kernel = solver.kernel();
    let dx = (max.x - min.x) / width.max(1) as Real;
    let height = (((max.y - min.y) / dx).round() as usize).max(1);
    let grid = CellGrid::new(&p.pos, kernel.support());
    let ghosts: Vec<Vector> = solver.boundary().map_or(Vec::new(), |b| b.pos.clone());
    let ghost_grid = CellGrid::new(&ghosts, kernel.support());
    let half = 0.5
        * (p.mass.first().copied().unwrap_or(1.0) / p.rho.first().copied().unwrap_or(1.0)).sqrt();
    let mut rgb = vec![0u8; 3 * width * height];
    for row in 0..height {
        for col in 0..width {
            let x = Vector::new(
                min.x + (col as Real + 0.5) * dx,
                max.y - (row as Real + 0.5) * dx,
            );
            let mut solid = false;
            ghost_grid.for_near(x, |g| {
                let d = ghosts[g] - x;
                solid |= d.x.abs() <= half && d.y.abs() <= half;
            });
            let (mut num, mut den) = (0.0, 0.0);
            grid.for_near(x, |i| {
                let r = (p.pos[i] - x).norm();
                if r < kernel.support() {
                    let w = kernel.value(r);
                    num += omega[i] * w;
                    den += w;
                }
            });
            let c = if solid {
                [128, 128, 128]
            } else if den > 0.0 {
                diverging(num / den / scale)
            } else {
                [0, 0, 0]
            };
            rgb[3 * (row * width + col)..3 * (row * width + col) + 3].copy_from_slice(&c);
        }
    }
    png_rgb(width, height, &rgb)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn checksums_match_their_definitions() {
        // The check value of CRC-32/ISO-HDLC for "123456789".
        assert_eq!(crc32(b"123456789"), 0xcbf4_3926);
    }

    #[test]
    fn a_png_has_its_chunks_and_size() {
        let img = png_rgb(300, 300, &vec![200u8; 3 * 300 * 300]);
        assert_eq!(&img[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&img[12..16], b"IHDR");
        assert_eq!(u32::from_be_bytes(img[16..20].try_into().unwrap()), 300);
        assert_eq!(&img[img.len() - 8..img.len() - 4], b"IEND");
        // The IDAT stream inflates back to the filtered rows.
        let len = u32::from_be_bytes(img[33..37].try_into().unwrap()) as usize;
        assert_eq!(&img[37..41], b"IDAT");
        let rows = miniz_oxide::inflate::decompress_to_vec_zlib(&img[41..41 + len]).unwrap();
        assert_eq!(rows.len(), 300 * (3 * 300 + 1));
        assert!(rows
            .chunks(901)
            .all(|r| r[0] == 0 && r[1..].iter().all(|&b| b == 200)));
        assert!(
            img.len() < 10_000,
            "a flat image compresses: {} bytes",
            img.len()
        );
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
