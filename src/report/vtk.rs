//! ParaView output: each frame one VTK XML PolyData file (`.vtp`, written by the `vtkio` crate) and
//! a `.pvd` collection that lists the frames with their times (written with `quick-xml`), so that
//! ParaView opens the whole run as one time series.
//!
//! A frame holds the fluid particles as vertices, in particle-id order, and each solid's outline as
//! lines ([`crate::solver::Boundary::outline`]: the surface the fluid meets, moved and deformed with
//! the solid). Point fields:
//! - `velocity` (3 components, z = 0) and `kind` on every point: 0 a fluid particle, 1 a point of a
//!   wall (an enclosure's side, an open line), 2 a point of a body's closed outline (the codes of
//!   the client's `kind` field);
//! - `pressure` (the equation of state, spec §2), `density`, `vorticity` (ω_i = Σ_j ∇_i W_ij ×
//!   (u_j − u_i) V_j, [`super::picture::vorticity`]) and `id` on the particles, NaN (`id` −1) on the
//!   outline points, which are geometry, not particles.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use quick_xml::events::{BytesDecl, Event};
use quick_xml::Writer;
use thiserror::Error;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, DataSet, IOBuffer, PolyDataPiece, Version, VertexNumbers, Vtk,
};

use super::picture::vorticity;
use crate::math::Real;
use crate::solver::Solver;
use crate::sph::eos;

/// `kind` of a fluid particle's point.
pub const KIND_FLUID: i32 = 0;
/// `kind` of a wall's point.
pub const KIND_WALL: i32 = 1;
/// `kind` of a point of a body's outline.
pub const KIND_BODY: i32 = 2;

/// What can go wrong writing the files.
#[derive(Debug, Error)]
pub enum VtkError {
    /// Creating the directory or a file.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The `.vtp` writer.
    #[error("{path}: {message}")]
    Vtk {
        /// The file.
        path: PathBuf,
        /// The writer's message.
        message: String,
    },
    /// The `.pvd` writer.
    #[error("{path}: {source}")]
    Xml {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: quick_xml::Error,
    },
}

/// The frames of one run: `DIR/STEM_00000.vtp`, … and `DIR/STEM.pvd`.
#[derive(Debug)]
pub struct VtkSeries {
    dir: PathBuf,
    stem: String,
    frames: Vec<(Real, String)>,
}

impl VtkSeries {
    /// A series in `dir` (created if missing), its files named after `stem`.
    pub fn new(dir: &Path, stem: &str) -> Result<Self, VtkError> {
        std::fs::create_dir_all(dir).map_err(|source| VtkError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        Ok(VtkSeries {
            dir: dir.to_path_buf(),
            stem: stem.to_string(),
            frames: Vec::new(),
        })
    }

    /// The series in `dir` continued by a resumed run (`run --resume --vtk DIR`): the frames that
    /// `DIR/STEM.pvd` lists before `time` are kept, and the new ones are numbered after them, so
    /// no earlier frame is overwritten. Without a collection there it is [`Self::new`].
    pub fn resume(dir: &Path, stem: &str, time: Real) -> Result<Self, VtkError> {
        let mut series = Self::new(dir, stem)?;
        let path = series.collection_path();
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(series),
            Err(source) => return Err(VtkError::Io { path, source }),
        };
        let xml = |source| VtkError::Xml {
            path: path.clone(),
            source,
        };
        let mut reader = quick_xml::Reader::from_str(&text);
        loop {
            match reader.read_event().map_err(xml)? {
                Event::Eof => break,
                Event::Empty(e) | Event::Start(e) if e.name().as_ref() == b"DataSet" => {
                    let (mut t, mut file) = (None, None);
                    for a in e.attributes().flatten() {
                        let value = a.unescape_value().map_err(xml)?.into_owned();
                        match a.key.as_ref() {
                            b"timestep" => t = value.parse::<Real>().ok(),
                            b"file" => file = Some(value),
                            _ => {}
                        }
                    }
                    if let (Some(t), Some(file)) = (t, file) {
                        if t < time {
                            series.frames.push((t, file));
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(series)
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    /// The collection file's path.
    pub fn collection_path(&self) -> PathBuf {
        self.dir.join(format!("{}.pvd", self.stem))
    }

    /// Writes the solver's state now as the next frame, then the collection (so that what was
    /// written stays readable when a run stops early).
    pub fn write_frame(&mut self, solver: &Solver) -> Result<PathBuf, VtkError> {
        self.write_frame_levels(&[(solver, solver.particles().len())])
    }

    /// [`Self::write_frame`] of a refined scene: every level's owners ([`frame_levels`]).
    pub fn write_frame_levels(&mut self, levels: &[(&Solver, usize)]) -> Result<PathBuf, VtkError> {
        let Some(&(solver, _)) = levels.first() else {
            return Err(VtkError::Vtk {
                path: self.dir.clone(),
                message: "a frame of no level".into(),
            });
        };
        let name = format!("{}_{:05}.vtp", self.stem, self.frames.len());
        let path = self.dir.join(&name);
        frame_levels(levels)
            .export(&path)
            .map_err(|e| VtkError::Vtk {
                path: path.clone(),
                message: e.to_string(),
            })?;
        self.frames.push((solver.time(), name));
        self.write_collection()?;
        Ok(path)
    }

    /// The `.pvd` collection: one `DataSet` per frame, `timestep` its time.
    fn write_collection(&self) -> Result<(), VtkError> {
        let path = self.collection_path();
        let file = File::create(&path).map_err(|source| VtkError::Io {
            path: path.clone(),
            source,
        })?;
        let mut w = Writer::new_with_indent(BufWriter::new(file), b' ', 2);
        let xml = |source| VtkError::Xml {
            path: path.clone(),
            source,
        };
        w.write_event(quick_xml::events::Event::Decl(BytesDecl::new(
            "1.0", None, None,
        )))
        .map_err(xml)?;
        w.create_element("VTKFile")
            .with_attributes([
                ("type", "Collection"),
                ("version", "0.1"),
                ("byte_order", "LittleEndian"),
            ])
            .write_inner_content(|w| {
                w.create_element("Collection")
                    .write_inner_content(|w| {
                        for (t, file) in &self.frames {
                            w.create_element("DataSet")
                                .with_attributes([
                                    ("timestep", t.to_string().as_str()),
                                    ("group", ""),
                                    ("part", "0"),
                                    ("file", file.as_str()),
                                ])
                                .write_empty()?;
                        }
                        Ok::<(), quick_xml::Error>(())
                    })
                    .map(|_| ())
            })
            .map_err(xml)?;
        w.into_inner()
            .into_inner()
            .map_err(|e| VtkError::Io {
                path: path.clone(),
                source: e.into_error(),
            })
            .map(|_| ())
    }
}

/// The solver's state as one PolyData: the fluid particles (vertices, id order) and the solids'
/// outlines (lines), with the fields of the module's doc.
pub fn frame(solver: &Solver) -> Vtk {
    frame_levels(&[(solver, solver.particles().len())])
}

/// A refined scene's state as one PolyData: each level's solver with its owner count (owners
/// first in its particles), the finest first; every level's owners as vertices (level by level,
/// id order within a level; each level's vorticity its own operator's), the solids' outlines
/// from the finest level, and with more than one level a `level` array (0 the finest, −1 on the
/// outlines). One level is [`frame`].
pub fn frame_levels(levels: &[(&Solver, usize)]) -> Vtk {
    let Some(&(solver, _)) = levels.first() else {
        return frame_levels_empty();
    };
    // (level, index) of every owner, level by level, in id order.
    let mut order: Vec<(usize, usize)> = Vec::new();
    let mut omegas = Vec::with_capacity(levels.len());
    for (l, &(s, owners)) in levels.iter().enumerate() {
        let p = s.particles();
        let mut ks: Vec<usize> = (0..owners.min(p.len())).collect();
        ks.sort_unstable_by_key(|&k| p.id[k]);
        order.extend(ks.into_iter().map(|k| (l, k)));
        omegas.push(vorticity(s));
    }
    let lines: Vec<Vec<_>> = solver.boundary().map_or(Vec::new(), |b| {
        (0..b.solids.len()).flat_map(|k| b.outline(k)).collect()
    });
    let outline_points: usize = lines.iter().map(Vec::len).sum();
    let n = order.len() + outline_points;
    let mut level = Vec::with_capacity(n);

    let mut points = Vec::with_capacity(3 * n);
    let mut velocity = Vec::with_capacity(3 * n);
    let (mut pressure, mut density, mut vort) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    let (mut kind, mut id) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for &(l, k) in &order {
        let s = levels[l].0;
        let (p, fluid) = (s.particles(), s.config().fluid);
        points.extend([p.pos[k].x, p.pos[k].y, 0.0]);
        velocity.extend([p.vel[k].x, p.vel[k].y, 0.0]);
        pressure.push(eos::pressure(&fluid, p.rho[k]));
        density.push(p.rho[k]);
        vort.push(omegas[l][k]);
        kind.push(KIND_FLUID);
        id.push(p.id[k] as i64);
        level.push(l as i32);
    }
    let (mut connectivity, mut offsets) = (Vec::new(), Vec::new());
    for line in &lines {
        let closed = line.len() > 2 && line.first().map(|p| p.0) == line.last().map(|p| p.0);
        let code = if closed { KIND_BODY } else { KIND_WALL };
        for (x, u) in line {
            connectivity.push((points.len() / 3) as u64);
            points.extend([x.x, x.y, 0.0]);
            velocity.extend([u.x, u.y, 0.0]);
            pressure.push(Real::NAN);
            density.push(Real::NAN);
            vort.push(Real::NAN);
            kind.push(code);
            id.push(-1);
            level.push(-1);
        }
        offsets.push(connectivity.len() as u64);
    }
    let verts = VertexNumbers::XML {
        connectivity: (0..order.len() as u64).collect(),
        offsets: (1..=order.len() as u64).collect(),
    };
    let scalar = |name: &str, data: IOBuffer| Attribute::scalars(name, 1).with_data(data);
    let mut point = vec![
        Attribute::vectors("velocity").with_data(IOBuffer::F64(velocity)),
        scalar("pressure", IOBuffer::F64(pressure)),
        scalar("density", IOBuffer::F64(density)),
        scalar("vorticity", IOBuffer::F64(vort)),
        scalar("kind", IOBuffer::I32(kind)),
        scalar("id", IOBuffer::I64(id)),
    ];
    if levels.len() > 1 {
        point.push(scalar("level", IOBuffer::I32(level)));
    }
    Vtk {
        version: Version::Auto,
        title: format!("sph-cosim t = {:e}", solver.time()),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::inline(PolyDataPiece {
            points: IOBuffer::F64(points),
            verts: Some(verts),
            lines: (!lines.is_empty()).then_some(VertexNumbers::XML {
                connectivity,
                offsets,
            }),
            polys: None,
            strips: None,
            data: Attributes {
                point,
                cell: Vec::new(),
            },
        }),
    }
}

/// An empty PolyData (a frame of no level).
fn frame_levels_empty() -> Vtk {
    Vtk {
        version: Version::Auto,
        title: "sph-cosim".into(),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::inline(PolyDataPiece {
            points: IOBuffer::F64(Vec::new()),
            verts: None,
            lines: None,
            polys: None,
            strips: None,
            data: Attributes::new(),
        }),
    }
}
