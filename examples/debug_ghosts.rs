use sph_cosim::scene::Scene;
use sph_cosim::solver::Solver;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let t: f64 = args[2].parse().unwrap();
    let s = Scene::load(&args[1], &args[3..].to_vec()).unwrap();
    let mut solver = Solver::new(s.solver_config(), s.particles()).unwrap();
    let mut tt = 0.0;
    while tt < t {
        tt += t / 10.0;
        solver.advance_to(tt, |_| {}).unwrap();
        let p = solver.particles();
        let mut idx: Vec<usize> = (0..p.len()).collect();
        idx.sort_by(|&a, &b| p.vel[b].norm().partial_cmp(&p.vel[a].norm()).unwrap());
        print!("t={tt:.3} fastest:");
        for &i in idx.iter().take(4) {
            print!(" id{} ({:.3},{:.3}) |u|={:.3};", p.id[i], p.pos[i].x, p.pos[i].y, p.vel[i].norm());
        }
        println!(" loads fy={:.1}", solver.body_loads(0).map(|l| l.force.y).unwrap_or(0.0));
    }
}
