//! A downstream robot control loop built on the crates directly: its own [`Recorder`]
//! (here a simulated sensor on a 100 Hz clock), the lsw-runtime [`Pipeline`], and its
//! own stop callback inside a fixed-rate loop.
//!
//! ```text
//! cargo run --release --example robot_loop -- MODEL_DIR [SECONDS]
//! ```
//!
//! MODEL_DIR comes from `aurasense train` (or the quickstart). Everything above `main`
//! stands in for the robot's own code; `main` is the integration, under 40 lines.

use std::convert::Infallible;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use lsw_hw::{BlockInfo, ErrorType, Recorder};
use lsw_runtime::{CallbackSink, Model, Output, Pipeline, PipelineConfig, StopCommand};

/// The robot's sensor: 10 ms blocks of a simulated field recording, on the sensor's
/// own clock (a real one would read its ADC here).
struct Sensor {
    samples: Vec<f32>,
    pos: usize,
    seq: u64,
}

impl ErrorType for Sensor {
    type Error = Infallible;
}

impl Recorder for Sensor {
    fn sample_rate(&self) -> u32 {
        96_000
    }
    fn read(&mut self, buf: &mut [f32]) -> Result<BlockInfo, Infallible> {
        let n = buf.len().min(self.samples.len() - self.pos);
        buf[..n].copy_from_slice(&self.samples[self.pos..self.pos + n]);
        let info = BlockInfo {
            sample_rate: 96_000,
            sequence: self.seq,
            first_sample: self.pos as u64,
            len: n,
            timestamp: BlockInfo::clock_time(self.pos as u64, 96_000),
            dropped: 0,
        };
        self.pos += n;
        self.seq += 1;
        Ok(info)
    }
}

/// The robot: moves while allowed.
static MAY_MOVE: AtomicBool = AtomicBool::new(false);

fn sensor(seconds: f64) -> Result<Sensor, Box<dyn std::error::Error>> {
    use lsw_sim::{scenario_trials, Scenario, ScenarioOptions, SimConfig, Simulator};
    let cfg = SimConfig::default();
    let specs = scenario_trials(
        &cfg,
        Scenario::FieldMovingArmStaticObject,
        7,
        &ScenarioOptions::default(),
    )?;
    let sim = Simulator::new(cfg, 7)?;
    let mut samples = Vec::new();
    for spec in specs.iter().filter(|s| s.day == 2) {
        samples.extend(sim.simulate_recording(spec)?.samples);
        if samples.len() as f64 >= seconds * 96_000.0 {
            break;
        }
    }
    Ok(Sensor {
        samples,
        pos: 0,
        seq: 0,
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = args.next().ok_or("usage: robot_loop MODEL_DIR [SECONDS]")?;
    let seconds: f64 = args.next().map_or(Ok(10.0), |s| s.parse())?;
    let model = Model::load(dir.as_ref())?;
    // The stop callback: the pipeline reports the state after every 10 ms block.
    let sink = CallbackSink(|cmd: StopCommand<'_>| match cmd {
        StopCommand::Stop { .. } => MAY_MOVE.store(false, Ordering::SeqCst),
        StopCommand::Clear { .. } => MAY_MOVE.store(true, Ordering::SeqCst),
    });
    let mut pipeline = Pipeline::new(sensor(seconds)?, &model, &PipelineConfig::default(), sink)?;
    // The fixed-rate control loop: one sensor block and one motion command per 10 ms.
    let period = Duration::from_millis(10);
    let (start, mut moving_ticks, mut ticks) = (Instant::now(), 0u64, 0u64);
    while !pipeline
        .step(&mut |out| {
            if let Output::Event(e) = out {
                println!("{:>7.2} s  {:?} ({})", e.time_s(), e.kind, e.reason);
            }
        })?
        .is_end()
    {
        ticks += 1;
        if MAY_MOVE.load(Ordering::SeqCst) {
            moving_ticks += 1; // robot.step_towards_goal()
        } // else: robot.hold()
        let due = period * ticks as u32;
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        if ticks as f64 * 0.01 >= seconds {
            break;
        }
    }
    println!("{ticks} ticks, moving in {moving_ticks}");
    Ok(())
}
