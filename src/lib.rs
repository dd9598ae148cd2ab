//! sph-cosim: a co-simulation service for 2D δ+-SPH fluids with rigid and deforming bodies.
//!
//! Layers (each knows only those below it): [`sph`] the numerical core; [`solver`] the pipeline and
//! the integrators; [`scene`] scene files and the builder; [`session`] simulations as FMI-like
//! co-simulation units and the sessions a server holds; [`service`] the gRPC service
//! (`sph_cosim.v1.CoSimulation`); [`report`] validation cases against their references. See
//! `docs/ARCHITECTURE.md` for the data flow of one step and of one `Step` call.
//!
//! Run a built-in scene for a few steps:
//!
//! ```
//! use sph_cosim::scene::Scene;
//! use sph_cosim::solver::Solver;
//!
//! let scene = Scene::load("taylor_green", &["resolution.particles=16".to_string()])?;
//! println!("passes: {:?}", scene.pipeline().pass_names());
//! let mut solver = Solver::new(scene.solver_config(), scene.particles())?;
//! solver.advance_to(0.01, |_| {})?;
//! assert!((solver.time() - 0.01).abs() < 1e-15);
//! assert!(solver.diagnostics().max_speed < 1.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod body;
pub mod fmi;
pub mod math;
pub mod report;
pub mod scene;
pub mod service;
pub mod session;
pub mod soak;
pub mod solver;
pub mod sph;
pub mod stress;
