use sph_cosim::scene::Scene;
use sph_cosim::solver::Solver;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let s = Scene::load(&args[1], &args[2..].to_vec()).unwrap();
    let solver = Solver::new(s.solver_config(), s.particles()).unwrap();
    let p = solver.particles();
    let mut idx: Vec<usize> = (0..p.len()).collect();
    idx.sort_by_key(|&i| p.id[i]);
    for &i in idx.iter() {
        let x = p.pos[i];
        if x.x < 0.2 && (x.y < 0.2 || x.y > 0.8 || (x.y*40.0) as i64 % 5 == 0) {
            println!("id {} pos ({:.4},{:.4}) acc ({:.4},{:.4}) drho {:.4}", p.id[i], x.x, x.y, p.acc[i].x, p.acc[i].y, p.drho[i]);
        }
    }
}
