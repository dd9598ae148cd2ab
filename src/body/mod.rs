//! Solids (DESIGN layer 2): shapes, wall enclosures, rigid-body dynamics and the loads the fluid puts
//! on them (spec §7–9). The ghost particles themselves live in the solver; this module says where
//! they are at t = 0 and how each solid moves.

#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod ghost_layout;
pub mod rigid;
pub mod shape;
pub mod undulation;

pub use ghost_layout::Ghosts;
pub use rigid::{BodyLoads, BodyState, Dof, GhostPressure, Motion, RigidBody, WallCondition};
pub use shape::{Shape, Walls};
pub use undulation::{Undulation, UndulationInput, UndulationState};

use crate::math::{Real, Vector};

/// One solid as the solver receives it: its constants and its ghosts at t = 0 (world frame, spec §7;
/// body-fitted or on the fluid's lattice, [`ghost_layout`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SolidSetup {
    /// Dynamics, wall condition and initial state.
    pub body: RigidBody,
    /// Ghost positions at t = 0.
    pub ghosts: Vec<Vector>,
    /// The volume V_j each ghost stands for (Δx² on the lattice), one per ghost.
    pub ghost_volumes: Vec<Real>,
    /// The surface the fluid meets at t = 0 (world frame), as polylines: a shape's closed outline
    /// (first point repeated last), or one segment per wall of an enclosure. For output only.
    pub outline: Vec<Vec<Vector>>,
    /// Whether it is a wall enclosure (the fluid inside it): never watched for the approach of
    /// another solid (`solver::proximity`).
    pub enclosure: bool,
}

impl SolidSetup {
    /// The centre the solver carries the solid by (r_c of its state at t = 0): the ghosts'
    /// centroid, weighted by their volumes, for a deforming solid (its centre of mass); the
    /// declared position otherwise.
    pub fn centre(&self) -> Vector {
        if self.body.undulation.is_none() {
            return self.body.initial.pos;
        }
        let total: Real = self.ghost_volumes.iter().sum();
        let moment: Vector = self
            .ghosts
            .iter()
            .zip(&self.ghost_volumes)
            .map(|(g, v)| g * *v)
            .sum();
        moment / total.max(Real::MIN_POSITIVE)
    }

    /// Whether the solid moves: a DOF that is not fixed, or an undulation.
    pub fn moves(&self) -> bool {
        !self.body.is_static() || self.body.undulation.is_some()
    }
}
