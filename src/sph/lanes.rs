//! Four neighbours at a time: the lane type of the pair loops and the loads that gather a
//! neighbour's fields into it.
//!
//! The pair loops (renormalisation, the main pass, shifting) walk a row of neighbour indices in
//! chunks of [`WIDTH`]; each lane holds one pair, and the per-particle sums are kept lane by lane
//! and added across the lanes once at the end of the row ([`sum`], in a fixed order whatever the
//! build's vector width),
//! so a row's result depends only on the row, never on the thread that runs it. The lanes are
//! `wide::f64x4`: two SSE2 registers on a baseline x86-64 build, one AVX register where the build
//! targets it (`.cargo/config.toml`).
//!
//! A short last chunk is padded with the row's own particle i and masked ([`valid`]): the padded
//! lanes contribute exact zeros.

use super::neighbors::Metric;
use crate::math::{Real, Vector};

pub use wide::f64x4 as Lanes;

/// Pairs per chunk.
pub const WIDTH: usize = 4;

/// A 2-vector of lanes: x and y of four pairs.
#[derive(Debug, Clone, Copy)]
pub struct LaneVector {
    /// x components.
    pub x: Lanes,
    /// y components.
    pub y: Lanes,
}

impl LaneVector {
    /// All zeros.
    #[inline(always)]
    pub fn zeros() -> Self {
        Self {
            x: Lanes::ZERO,
            y: Lanes::ZERO,
        }
    }

    /// The same vector in every lane.
    #[inline(always)]
    pub fn splat(v: Vector) -> Self {
        Self {
            x: Lanes::splat(v.x),
            y: Lanes::splat(v.y),
        }
    }

    /// a·b per lane (x products first, as `Vector::dot`).
    #[inline(always)]
    pub fn dot(self, b: Self) -> Lanes {
        self.x * b.x + self.y * b.y
    }

    /// |a|² per lane.
    #[inline(always)]
    pub fn norm_squared(self) -> Lanes {
        self.dot(self)
    }

    /// a·s per lane.
    #[inline(always)]
    pub fn scale(self, s: Lanes) -> Self {
        Self {
            x: self.x * s,
            y: self.y * s,
        }
    }

    /// The four lanes added into one vector.
    #[inline(always)]
    pub fn reduce_add(self) -> Vector {
        Vector::new(sum(self.x), sum(self.y))
    }
}

impl std::ops::Add for LaneVector {
    type Output = Self;
    #[inline(always)]
    fn add(self, b: Self) -> Self {
        Self {
            x: self.x + b.x,
            y: self.y + b.y,
        }
    }
}

impl std::ops::Sub for LaneVector {
    type Output = Self;
    #[inline(always)]
    fn sub(self, b: Self) -> Self {
        Self {
            x: self.x - b.x,
            y: self.y - b.y,
        }
    }
}

impl std::ops::AddAssign for LaneVector {
    #[inline(always)]
    fn add_assign(&mut self, b: Self) {
        self.x += b.x;
        self.y += b.y;
    }
}

/// The four lanes added as (l0 + l1) + (l2 + l3), the same on every build (`wide`'s own
/// `reduce_add` pairs the lanes differently with and without AVX).
#[inline(always)]
pub fn sum(v: Lanes) -> Real {
    let a = v.to_array();
    (a[0] + a[1]) + (a[2] + a[3])
}

/// The indices of one chunk of `row` (at most [`WIDTH`] entries), padded with `pad`.
#[inline(always)]
pub fn chunk_indices(chunk: &[u32], pad: usize) -> [usize; WIDTH] {
    let mut j = [pad; WIDTH];
    for (slot, &k) in j.iter_mut().zip(chunk) {
        *slot = k as usize;
    }
    j
}

/// All-ones lanes for the first `len` lanes of a chunk, zeros after (the padding).
#[inline(always)]
pub fn valid(len: usize) -> Lanes {
    let lane = Lanes::new([0.0, 1.0, 2.0, 3.0]);
    lane.simd_lt(Lanes::splat(len as Real))
}

/// vectors[j] for the chunk's indices.
#[inline(always)]
pub fn gather_vector(vectors: &[Vector], j: [usize; WIDTH]) -> LaneVector {
    let (a, b, c, d) = (vectors[j[0]], vectors[j[1]], vectors[j[2]], vectors[j[3]]);
    LaneVector {
        x: Lanes::new([a.x, b.x, c.x, d.x]),
        y: Lanes::new([a.y, b.y, c.y, d.y]),
    }
}

/// Four fields of one particle that a pair loop reads together, packed so that one load brings
/// them all (x, y, V, ρ for the geometry loops; u_x, u_y, p and a spare for the main pass).
pub type Record = [Real; WIDTH];

/// records[j] for the chunk's indices, transposed: field k of the four neighbours in lane vector k.
#[inline(always)]
pub fn gather_records(records: &[Record], j: [usize; WIDTH]) -> [Lanes; WIDTH] {
    Lanes::transpose([
        Lanes::new(records[j[0]]),
        Lanes::new(records[j[1]]),
        Lanes::new(records[j[2]]),
        Lanes::new(records[j[3]]),
    ])
}

/// Sets `out` to `record(k)` for k < n, in parallel (allocates only when n exceeds its capacity).
pub fn pack_records<F>(out: &mut Vec<Record>, n: usize, record: F)
where
    F: Fn(usize) -> Record + Sync,
{
    use rayon::prelude::*;
    out.resize(n, [0.0; WIDTH]);
    out.par_iter_mut()
        .enumerate()
        .with_min_len(4096)
        .for_each(|(k, r)| *r = record(k));
}

/// Lanes from up to four values, padded with zeros.
#[inline(always)]
pub fn load_padded(values: &[Real]) -> Lanes {
    let mut a = [0.0; WIDTH];
    for (slot, &v) in a.iter_mut().zip(values) {
        *slot = v;
    }
    Lanes::new(a)
}

/// Writes into `out` the entries j of `row` (a neighbour row of particle i at `ri`, `fields` its
/// records with x, y first) with |r_j − r_i|² < `radius2`, in row order, and returns how many.
/// `out` needs [`WIDTH`] slots of room beyond the count: each chunk writes its four lanes at the
/// slots counted by the lanes kept before them, and a lane not kept is overwritten by the next one
/// that is (no branch per entry).
#[inline(always)]
pub fn compact_within<M: Metric>(
    row: &[u32],
    i: usize,
    ri: LaneVector,
    fields: &[Record],
    metric: &M,
    radius2: Lanes,
    out: &mut [u32],
) -> usize {
    let mut kept = 0usize;
    for chunk in row.chunks(WIDTH) {
        let j = chunk_indices(chunk, i);
        let [x, y, _, _] = gather_records(fields, j);
        let r2 = metric.delta_lanes(LaneVector { x, y }, ri).norm_squared();
        let bits = (less(r2, radius2) & valid(chunk.len())).to_bitmask();
        kept += compact_chunk(&mut out[kept..kept + WIDTH], j, bits);
    }
    kept
}

/// Writes the chunk's indices `j` whose lanes are set in `bits` to the front of `window`, in lane
/// order, and returns how many: lane k goes to the slot counted by the lanes kept before it, and
/// a lane not kept is overwritten by the next one that is (no branch per lane).
#[inline(always)]
pub fn compact_chunk(window: &mut [u32], j: [usize; WIDTH], bits: u32) -> usize {
    let mut kept = 0usize;
    for (k, &jk) in j.iter().enumerate() {
        window[kept] = jk as u32;
        kept += ((bits >> k) & 1) as usize;
    }
    kept
}

/// `if_true` where `mask` is set, else 0 (masks are all-ones or all-zeros lanes).
#[inline(always)]
pub fn keep(mask: Lanes, if_true: Lanes) -> Lanes {
    mask & if_true
}

/// x > y per lane, as a mask.
#[inline(always)]
pub fn greater(x: Lanes, y: Lanes) -> Lanes {
    x.simd_gt(y)
}

/// x < y per lane, as a mask.
#[inline(always)]
pub fn less(x: Lanes, y: Lanes) -> Lanes {
    x.simd_lt(y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padding_is_masked_and_gathers_follow_indices() {
        let v = [10.0, 11.0, 12.0, 13.0, 14.0];
        let j = chunk_indices(&[4, 1], 0);
        assert_eq!(j, [4, 1, 0, 0]);
        assert_eq!(
            Lanes::new(j.map(|k| v[k])).to_array(),
            [14.0, 11.0, 10.0, 10.0]
        );
        assert_eq!(
            keep(valid(2), Lanes::new(j.map(|k| v[k]))).to_array(),
            [14.0, 11.0, 0.0, 0.0]
        );
        assert_eq!(valid(4).to_bitmask(), 0b1111);
        assert_eq!(valid(0).to_bitmask(), 0);
        let p = [Vector::new(1.0, 2.0), Vector::new(3.0, 4.0)];
        let g = gather_vector(&p, [1, 0, 1, 1]);
        assert_eq!(g.x.to_array(), [3.0, 1.0, 3.0, 3.0]);
        assert_eq!(g.y.to_array(), [4.0, 2.0, 4.0, 4.0]);
        assert_eq!(g.reduce_add(), Vector::new(10.0, 14.0));
        let recs = [[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]];
        let [a, b, c, d] = gather_records(&recs, [1, 0, 0, 1]);
        assert_eq!(a.to_array(), [5.0, 1.0, 1.0, 5.0]);
        assert_eq!(b.to_array(), [6.0, 2.0, 2.0, 6.0]);
        assert_eq!(c.to_array(), [7.0, 3.0, 3.0, 7.0]);
        assert_eq!(d.to_array(), [8.0, 4.0, 4.0, 8.0]);
        assert_eq!(load_padded(&[1.0, 2.0]).to_array(), [1.0, 2.0, 0.0, 0.0]);
        assert_eq!(sum(Lanes::new([1.0, 2.0, 3.0, 4.0])), 10.0);
        let mut window = [0u32; WIDTH];
        assert_eq!(compact_chunk(&mut window, [7, 8, 9, 10], 0b1010), 2);
        assert_eq!(window[..2], [8, 10]);
    }
}
