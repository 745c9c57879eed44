//! One module per subcommand: its `Args` (clap) and `run`.

pub mod analyze;
pub mod bench;
pub mod calibrate;
pub mod detect;
pub mod eval;
pub mod quantize;
pub mod record;
pub mod run;
pub mod score;
pub mod simulate;
pub mod svm;
pub mod threshold;
pub mod train;
mod wav_common;
