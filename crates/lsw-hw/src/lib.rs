//! # lsw-hw
//!
//! Hardware abstraction for AuraSense: the exciter (DAC), the recorder, the robot's
//! stop input and joint state, WAV files and the dataset format.

pub mod error;
pub mod wav;

pub use error::{Error, ErrorKind, ErrorType, HwError, Result};
