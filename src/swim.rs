//! `sph-cosim swim`: the swimming demo. A built-in PI controller holds a target surge speed of an
//! undulating fish (the `fish_control` scene by default) by changing its undulation frequency at
//! every communication step, through the same co-simulation unit a gRPC client drives
//! ([`Simulation`]); then a summary with the cruise speed and a PNG of the vorticity around the fish.

use std::time::Instant;

use anyhow::{bail, Context, Result};
use sph_cosim::math::{Real, Vector};
use sph_cosim::report::picture::{default_window, frame_size, View};
use sph_cosim::report::plots::png;
use sph_cosim::report::validation::ValidationOptions;
use sph_cosim::scene::{apply_overrides, builtin_source, Scene, ShapeDecl};
use sph_cosim::session::simulation::{Simulation, StepStatus};

/// `swim` options.
#[derive(clap::Args)]
pub struct SwimArgs {
    /// Built-in scene or .toml file with an undulating `[[body]]`.
    #[arg(long, default_value = "fish_control")]
    pub scene: String,
    /// Undulation periods to simulate (of the initial frequency).
    #[arg(long, default_value_t = 10.0)]
    pub periods: f64,
    /// Target surge speed in body lengths per initial period (fish_control cruises at about 0.14
    /// L/T at f = 1 at its default resolution; the default is a little above half of that).
    #[arg(long, default_value_t = 0.08)]
    pub target: f64,
    /// Proportional gain, frequency change per unit speed error (in the scene's units, scaled by
    /// the initial frequency over L/T).
    #[arg(long, default_value_t = 8.0)]
    pub kp: f64,
    /// Integral gain per unit speed error and period.
    #[arg(long, default_value_t = 4.0)]
    pub ki: f64,
    /// Where the vorticity picture goes.
    #[arg(long, default_value = "fish_vorticity.png")]
    pub png: std::path::PathBuf,
    /// Also animate the wake: a GIF of the vorticity around the fish over the last
    /// --gif-periods periods, a frame every communication step (a tenth of a period).
    #[arg(long, value_name = "FILE")]
    pub gif: Option<std::path::PathBuf>,
    /// With --gif: how many of the last periods it shows.
    #[arg(long, default_value_t = 2.0, requires = "gif")]
    pub gif_periods: f64,
}

/// The GIF of `swim --gif`: RGB frames at one colour scale, encoded at the end.
struct GifRecorder {
    path: std::path::PathBuf,
    frames: Vec<Vec<u8>>,
    size: (usize, usize),
    scale: Option<Real>,
}

impl GifRecorder {
    /// Adds the frame of the fish now (the colour scale is the first frame's).
    fn capture(&mut self, scene: &Scene, sim: &Simulation) {
        let (view, rgb) = fish_frame(scene, sim, GIF_WIDTH, self.scale);
        self.scale = Some(view.scale);
        self.size = frame_size(&view, GIF_WIDTH);
        self.frames.push(rgb);
    }

    /// Writes the GIF: looping, a tenth of a second a frame (one period a second).
    fn finish(self) -> Result<()> {
        let (w, h) = self.size;
        let file = std::fs::File::create(&self.path)
            .with_context(|| format!("creating {}", self.path.display()))?;
        let mut encoder = gif::Encoder::new(std::io::BufWriter::new(file), w as u16, h as u16, &[])
            .context("starting the GIF")?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .context("writing the GIF")?;
        for rgb in &self.frames {
            let mut frame = gif::Frame::from_rgb_speed(w as u16, h as u16, rgb, 10);
            frame.delay = 10;
            encoder
                .write_frame(&frame)
                .with_context(|| format!("writing {}", self.path.display()))?;
        }
        Ok(())
    }
}

/// Width of the GIF's frames, pixels.
const GIF_WIDTH: usize = 640;

/// The vorticity frame of [`default_window`] (3 L × 1.5 L around the fish) at `width` pixels, at
/// colour scale `scale` (else the field's 99th percentile): the view and RGB.
fn fish_frame(
    scene: &Scene,
    sim: &Simulation,
    width: usize,
    scale: Option<Real>,
) -> (View, Vec<u8>) {
    let (c, half, _) = default_window(scene, sim.solver());
    sim.vorticity_frame(c, half, width, scale)
}

/// [`fish_frame`] as PNG.
fn fish_picture(
    scene: &Scene,
    sim: &Simulation,
    width: usize,
    scale: Option<Real>,
) -> (View, Vec<u8>) {
    let (view, rgb) = fish_frame(scene, sim, width, scale);
    let (w, h) = frame_size(&view, width);
    (view, png(w, h, rgb))
}

/// Runs the demo.
pub fn swim(
    args: SwimArgs,
    options: ValidationOptions,
    mut progress: impl FnMut(&sph_cosim::solver::Solver, Real),
) -> Result<()> {
    if !(args.periods.is_finite() && args.periods > 0.0) {
        bail!("--periods must be finite and > 0 (got {})", args.periods);
    }
    if !(args.gif_periods.is_finite() && args.gif_periods > 0.0) {
        bail!(
            "--gif-periods must be finite and > 0 (got {})",
            args.gif_periods
        );
    }
    if !(args.target.is_finite() && args.target > 0.0) {
        bail!("--target must be finite and > 0 (got {})", args.target);
    }
    let source = if args.scene.ends_with(".toml") {
        std::fs::read_to_string(&args.scene).with_context(|| format!("reading {}", args.scene))?
    } else {
        builtin_source(&args.scene)?.to_string()
    };
    let source = apply_overrides(&source, &options.scene_overrides())?;
    let scene = Scene::from_toml(&source)?;
    let Some(k) = scene.body.iter().position(|b| b.undulation.is_some()) else {
        bail!(
            "scene `{}` has no undulating [[body]] (a `naca` shape with [body.undulation])",
            scene.name
        );
    };
    let body = &scene.body[k];
    let length = match &body.shape {
        ShapeDecl::Naca { chord, .. } => *chord,
        _ => 1.0,
    };
    let name = body.name.clone();
    let mut sim = Simulation::new(&source, &[], u64::MAX).map_err(|e| anyhow::anyhow!("{e}"))?;
    let vars = sim.variables();
    let freq = vars
        .by_name(&format!("{name}.frequency"))
        .context("the body has no frequency input")?
        .clone();
    let f0 = freq.start;
    let (f_lo, f_hi) = (freq.min, freq.max);
    // Speeds in L/T of the initial period.
    let unit = length * f0;
    let dt = 0.1 / f0;
    let steps = (args.periods / f0 / dt).ceil() as usize;
    let t_end = steps as Real * dt;
    println!(
        "swimming demo: scene {} ({} fluid particles, {} ghosts), body `{name}`, target {} L/T, {} periods",
        scene.name,
        sim.fluid_particles(),
        sim.ghost_particles(),
        args.target,
        args.periods
    );
    let started = Instant::now();
    let (mut smooth, mut integral, mut f) = (0.0, 0.0, f0);
    let mut history = Vec::with_capacity(steps);
    let never = || false;
    let mut gif = args.gif.as_ref().map(|path| GifRecorder {
        path: path.clone(),
        frames: Vec::new(),
        size: (0, 0),
        scale: None,
    });
    let gif_from = t_end - args.gif_periods / f0;
    for step in 0..steps {
        let t = sim.time();
        let out = sim
            .step(t, dt, &[(freq.value_reference, f)], u64::MAX, &never)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        if out.status == StepStatus::Discard {
            println!("step {step} discarded: {}", out.message);
            break;
        }
        progress(sim.solver(), t_end);
        let Some(report) = sim.body_report(k) else {
            bail!("the body disappeared from the session");
        };
        let heading = report.swimming.map_or(Vector::new(1.0, 0.0), |w| w.heading);
        let surge = report.state.vel.dot(&heading) / unit;
        let a = (dt * f).min(1.0);
        smooth += a * (surge - smooth);
        let error = args.target - smooth;
        let wanted = f0 * (1.0 + args.kp * error + args.ki * (integral + error * dt * f0));
        let next = wanted.clamp(f_lo, f_hi);
        if next == wanted {
            integral += error * dt * f0;
        }
        f = next;
        history.push((sim.time(), smooth, f));
        if let Some(g) = gif.as_mut() {
            if sim.time() >= gif_from - 1e-9 * dt {
                g.capture(&scene, &sim);
            }
        }
    }
    let wall = started.elapsed().as_secs_f64();
    let simulated = sim.time();
    let report = sim.body_report(k).context("no body report")?;
    let swimming = report.swimming.context("the body does not undulate")?;
    let cruise = swimming.propulsion.mean_speed;
    println!("summary:");
    println!(
        "  simulated       {simulated:.4} s = {:.2} periods of the initial frequency",
        simulated * f0
    );
    println!(
        "  wall time       {wall:.1} s ({:.1} s per period)",
        wall / (simulated * f0).max(1e-12)
    );
    println!(
        "  cruise speed    {cruise:.4e} m/s = {:.4} L/s = {:.4} L/T (mean over the last period), target {} L/T",
        cruise / length,
        cruise / unit,
        args.target
    );
    println!("  frequency       {f:.4} (started at {f0}, bounds [{f_lo}, {f_hi}])");
    println!(
        "  Froude eff.     {:.4}",
        swimming.propulsion.froude_efficiency
    );
    println!(
        "  mean power      {:.4e} W/m",
        swimming.propulsion.mean_power
    );
    println!(
        "  max |rho/rho0-1| {:.4e}",
        sim.diagnostics().max_density_deviation
    );
    let (view, png) = fish_picture(&scene, &sim, 900, None);
    std::fs::write(&args.png, png).with_context(|| format!("writing {}", args.png.display()))?;
    println!(
        "  vorticity       {} (colour scale ±{:.3e} 1/s, blue clockwise)",
        args.png.display(),
        view.scale
    );
    if let Some(gif) = gif {
        let frames = gif.frames.len();
        gif.finish()?;
        println!(
            "  animation       {} ({frames} frames over the last {} periods)",
            args.gif
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string()),
            args.gif_periods
        );
    }
    Ok(())
}
