//! The stage loops of the integrators (spec §11): classic RK4 and the drift–kick–drift leapfrog,
//! with the solids' stage updates in the same weights.

use super::*;
use rayon::prelude::*;
impl Solver {
    pub(super) fn rk4<M: Metric>(&mut self, metric: &M, dt: Real) {
        use integrator::{RK4_NODES, RK4_WEIGHTS};
        let t0 = self.time;
        for stage in 0..4 {
            self.rhs(metric, stage == 0, stage == 3);
            let w = RK4_WEIGHTS[stage];
            let Self {
                particles: p, work, ..
            } = self;
            let start = &work.start;
            let acc = &p.acc;
            let drho = &p.drho;
            let m = *metric;
            p.pos
                .par_iter_mut()
                .zip(p.vel.par_iter_mut())
                .zip(p.rho.par_iter_mut())
                .zip(work.sum.par_iter_mut())
                .enumerate()
                .with_min_len(2048)
                .for_each(|(i, (((x, u), r), s))| {
                    let k = RkSum {
                        pos: *u,
                        vel: acc[i],
                        rho: drho[i],
                    };
                    if stage == 0 {
                        *s = RkSum {
                            pos: k.pos * w,
                            vel: k.vel * w,
                            rho: k.rho * w,
                        };
                    } else {
                        s.pos += k.pos * w;
                        s.vel += k.vel * w;
                        s.rho += k.rho * w;
                    }
                    let s0 = start[i];
                    if stage < 3 {
                        let c = RK4_NODES[stage] * dt;
                        *x = m.wrap(s0.pos + k.pos * c);
                        *u = s0.vel + k.vel * c;
                        *r = s0.rho + k.rho * c;
                    } else {
                        *x = m.wrap(s0.pos + s.pos * dt);
                        *u = s0.vel + s.vel * dt;
                        *r = s0.rho + s.rho * dt;
                    }
                });
            if let Some(b) = &mut self.boundary {
                let c = if stage < 3 { RK4_NODES[stage] } else { 1.0 };
                b.rk_stage(stage == 0, stage == 3, w, c, dt, t0, t0 + c * dt);
            }
        }
    }

    pub(super) fn leapfrog<M: Metric>(&mut self, metric: &M, dt: Real) {
        let half = 0.5 * dt;
        let m = *metric;
        let t0 = self.time;
        {
            let Self {
                particles: p, work, ..
            } = self;
            let start = &work.start;
            p.pos
                .par_iter_mut()
                .zip(p.vel.par_iter_mut())
                .zip(p.rho.par_iter_mut())
                .zip(start.par_iter())
                .with_min_len(2048)
                .for_each(|(((x, u), r), s)| {
                    *x = m.wrap(s.pos + s.vel * half);
                    *u = s.vel + s.acc * half;
                    *r = s.rho + s.drho * half;
                });
        }
        if let Some(b) = &mut self.boundary {
            b.leapfrog(false, dt, t0, t0 + half);
        }
        self.rhs(metric, true, true);
        if let Some(b) = &mut self.boundary {
            b.leapfrog(true, dt, t0, t0 + dt);
        }
        let Self {
            particles: p, work, ..
        } = self;
        let start = &work.start;
        let acc = &p.acc;
        let drho = &p.drho;
        p.pos
            .par_iter_mut()
            .zip(p.vel.par_iter_mut())
            .zip(p.rho.par_iter_mut())
            .enumerate()
            .with_min_len(2048)
            .for_each(|(i, ((x, u), r))| {
                let s = start[i];
                let u1 = s.vel + acc[i] * dt;
                *x = m.wrap(s.pos + (s.vel + u1) * half);
                *u = u1;
                *r = s.rho + drho[i] * dt;
            });
    }
}
