//! Write the forward-pass fixture `tests/fixtures/cnn_forward/` of lsw-nn: a tiny
//! checkpoint (`model.safetensors`, `config.json`, `training.json`) and `input.json`.
//! `tests/fixtures/gen_cnn_forward_reference.py` then computes `expected.json` from them
//! with numpy, following docs/checkpoint-format.md.
//!
//! ```text
//! cargo run -p lsw-nn --example write_cnn_forward_fixture
//! python3 crates/lsw-nn/tests/fixtures/gen_cnn_forward_reference.py
//! ```
//!
//! The network has odd lengths (window 45 -> 23 -> 12 -> 6) so that the padding and the
//! floor in the output length matter, and is trained five steps so that batch-norm
//! scale, shift and running statistics are all away from their initial values.
use std::path::PathBuf;

use anyhow::Result;
use lsw_nn::checkpoint::{self, TrainingMeta};
use lsw_nn::{CnnConfig, Device, TrainConfig, Trainer};

fn main() -> Result<()> {
    // The paper's layer type with window = context = 45, 3 layers of 5 channels.
    let mut cfg = CnnConfig::paper();
    (cfg.window, cfg.context, cfg.layers, cfg.channels) = (45, 45, 3, 5);
    let train = TrainConfig {
        learning_rate: 5e-2,
        progress: false,
        seed: 21,
        ..TrainConfig::fast()
    };
    let mut t = Trainer::new(&cfg, &train, &Device::Cpu)?;
    let wl = t.model().window_len();
    let batch: Vec<f32> = (0..8 * wl)
        .map(|i| ((i * 53 % 97) as f32 / 40.0) - 1.1)
        .collect();
    let labels: Vec<u32> = (0..8).map(|i| i % 2).collect();
    for _ in 0..5 {
        t.step_on(&batch, &labels)?;
    }
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cnn_forward");
    std::fs::create_dir_all(&dir)?;
    checkpoint::save(&dir, t.model(), &TrainingMeta::default(), None)?;
    let input: Vec<f32> = (0..4 * wl)
        .map(|i| (((i * 29 + 7) % 89) as f32 / 30.0) - 1.4)
        .collect();
    std::fs::write(dir.join("input.json"), serde_json::to_string(&input)?)?;
    println!("wrote {}", dir.display());
    Ok(())
}
