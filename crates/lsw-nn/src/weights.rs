//! The CNN's parameters as plain f32 arrays: what a checkpoint's `model.safetensors`
//! holds, without candle.
//!
//! [`CnnWeights`] is the inference side's view of a network: its [`CnnConfig`] and every
//! tensor of [`expected_tensors`] by name, checked for the exact set of names, the
//! shapes and finite values when it is made. The [`engine`](crate::engine) is built from
//! it, [`checkpoint::load_weights`](crate::checkpoint::load_weights) reads it from a
//! checkpoint folder and [`checkpoint::save_weights`](crate::checkpoint::save_weights)
//! writes one, so a robot's build that only runs inference needs neither candle nor the
//! `train` feature. With `train`, `CnnModel::weights` and `CnnModel::from_weights`
//! convert both ways.
//!
//! ```
//! use lsw_nn::{CnnConfig, CnnWeights};
//! # fn main() -> lsw_nn::Result<()> {
//! let cfg = CnnConfig { window: 64, context: 128, layers: 3, channels: 8, ..CnnConfig::paper() };
//! let w = CnnWeights::init(&cfg, 42)?;
//! assert_eq!(w.get("conv1.weight").map(<[f32]>::len), Some(8 * 2 * 7));
//! let bytes = w.to_safetensors()?;
//! let back = CnnWeights::from_safetensors(&cfg, &bytes)?;
//! assert_eq!(back, w);
//! # Ok(())
//! # }
//! ```

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::config::CnnConfig;
use crate::error::{NnError, Result};

/// Classes of the head: 0 = no obstacle, 1 = obstacle.
pub const N_CLASSES: usize = 2;

/// Every tensor of a config: name and shape, sorted by name.
///
/// # Errors
/// An invalid config.
pub fn expected_tensors(cfg: &CnnConfig) -> Result<Vec<(String, Vec<usize>)>> {
    cfg.validate()?;
    let mut v = Vec::new();
    let mut cin = cfg.in_channels();
    for i in 1..=cfg.layers {
        v.push((
            format!("conv{i}.weight"),
            vec![cfg.channels, cin, cfg.kernel],
        ));
        for p in ["weight", "bias", "running_mean", "running_var"] {
            v.push((format!("bn{i}.{p}"), vec![cfg.channels]));
        }
        cin = cfg.channels;
    }
    v.push(("head.weight".into(), vec![N_CLASSES, cfg.head_inputs()?]));
    v.push(("head.bias".into(), vec![N_CLASSES]));
    v.sort();
    Ok(v)
}

/// A named tensor: name, shape, row-major values.
pub(crate) type NamedTensor = (String, Vec<usize>, Vec<f32>);

/// A tensor: its shape and row-major values.
#[derive(Debug, Clone, PartialEq)]
struct Array {
    shape: Vec<usize>,
    values: Vec<f32>,
}

/// A network's config and every parameter tensor, checked (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct CnnWeights {
    config: CnnConfig,
    tensors: BTreeMap<String, Array>,
}

/// A standard normal sample by Box-Muller.
fn normal(rng: &mut ChaCha8Rng) -> f32 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

impl CnnWeights {
    /// Weights from named tensors `(name, shape, values)`: exactly the names and shapes
    /// of [`expected_tensors`]`(config)`, every value finite.
    ///
    /// # Errors
    /// An invalid config; [`NnError::InvalidData`] for a missing, extra, mis-shaped or
    /// non-finite tensor (the message names it).
    pub fn new(
        config: &CnnConfig,
        tensors: impl IntoIterator<Item = (String, Vec<usize>, Vec<f32>)>,
    ) -> Result<Self> {
        let expected = expected_tensors(config)?;
        let want: BTreeMap<&str, &Vec<usize>> =
            expected.iter().map(|(n, s)| (n.as_str(), s)).collect();
        let mut out = BTreeMap::new();
        for (name, shape, values) in tensors {
            let Some(&want_shape) = want.get(name.as_str()) else {
                return Err(NnError::InvalidData {
                    reason: format!("unexpected tensor {name:?} (does the config match?)"),
                });
            };
            if &shape != want_shape {
                return Err(NnError::InvalidData {
                    reason: format!("{name}: shape {shape:?}, expected {want_shape:?}"),
                });
            }
            let n: usize = shape.iter().product();
            if values.len() != n {
                return Err(NnError::InvalidData {
                    reason: format!("{name}: {} values for shape {shape:?}", values.len()),
                });
            }
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(NnError::InvalidData {
                    reason: format!("{name}: non-finite value at flat index {i}"),
                });
            }
            if out.insert(name.clone(), Array { shape, values }).is_some() {
                return Err(NnError::InvalidData {
                    reason: format!("tensor {name:?} given twice"),
                });
            }
        }
        if let Some((name, _)) = expected.iter().find(|(n, _)| !out.contains_key(n)) {
            return Err(NnError::InvalidData {
                reason: format!("missing tensor {name:?}"),
            });
        }
        Ok(Self {
            config: config.clone(),
            tensors: out,
        })
    }

    /// Seeded initial values (repeatable): He-normal conv weights (std
    /// `sqrt(2 / (in * kernel))`), batch norm weight 1, bias 0, running mean 0, running
    /// variance 1, head weights uniform in `+-1/sqrt(fan_in)` and bias 0. The values
    /// are drawn in layer order, so they do not depend on the names' sort order.
    ///
    /// # Errors
    /// An invalid config.
    pub fn init(config: &CnnConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::new();
        let mut cin = config.in_channels();
        for i in 1..=config.layers {
            let shape = vec![config.channels, cin, config.kernel];
            let std = (2.0 / (cin * config.kernel) as f32).sqrt();
            let vals = (0..config.channels * cin * config.kernel)
                .map(|_| normal(&mut rng) * std)
                .collect();
            out.push((format!("conv{i}.weight"), shape, vals));
            let c = config.channels;
            out.push((format!("bn{i}.weight"), vec![c], vec![1.0; c]));
            out.push((format!("bn{i}.bias"), vec![c], vec![0.0; c]));
            out.push((format!("bn{i}.running_mean"), vec![c], vec![0.0; c]));
            out.push((format!("bn{i}.running_var"), vec![c], vec![1.0; c]));
            cin = config.channels;
        }
        let h = config.head_inputs()?;
        let bound = 1.0 / (h as f32).sqrt();
        let vals = (0..N_CLASSES * h)
            .map(|_| rng.random_range(-bound..bound))
            .collect();
        out.push(("head.weight".into(), vec![N_CLASSES, h], vals));
        out.push(("head.bias".into(), vec![N_CLASSES], vec![0.0; N_CLASSES]));
        Self::new(config, out)
    }

    /// The network's config.
    pub fn config(&self) -> &CnnConfig {
        &self.config
    }

    /// The values of tensor `name` (row-major), if the network has it.
    pub fn get(&self, name: &str) -> Option<&[f32]> {
        self.tensors.get(name).map(|a| a.values.as_slice())
    }

    /// The shape of tensor `name`, if the network has it.
    pub fn shape(&self, name: &str) -> Option<&[usize]> {
        self.tensors.get(name).map(|a| a.shape.as_slice())
    }

    /// Every tensor as `(name, shape, values)`, sorted by name.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &[usize], &[f32])> {
        self.tensors
            .iter()
            .map(|(n, a)| (n.as_str(), a.shape.as_slice(), a.values.as_slice()))
    }

    /// The tensor `name`, which [`CnnWeights::new`] guaranteed to exist.
    pub(crate) fn tensor(&self, name: &str) -> Result<&[f32]> {
        self.get(name).ok_or_else(|| NnError::InvalidData {
            reason: format!("model has no tensor {name}"),
        })
    }

    /// The safetensors bytes of every tensor (f32 little endian, names sorted): the
    /// `model.safetensors` of a checkpoint.
    ///
    /// # Errors
    /// [`NnError::InvalidData`] if safetensors refuses the tensors.
    pub fn to_safetensors(&self) -> Result<Vec<u8>> {
        to_safetensors(self.iter())
    }

    /// Parse safetensors `bytes` holding exactly the tensors of `config` (dtype f32,
    /// the expected shapes, finite values).
    ///
    /// # Errors
    /// [`NnError::InvalidData`] for a malformed or truncated file, a missing or extra
    /// tensor, another dtype or shape, or a non-finite value.
    pub fn from_safetensors(config: &CnnConfig, bytes: &[u8]) -> Result<Self> {
        let expected = expected_tensors(config)?;
        let tensors = read_safetensors(bytes, &expected)?;
        Self::new(config, tensors)
    }
}

/// Safetensors bytes of `(name, shape, values)` tensors, sorted by name.
pub(crate) fn to_safetensors<'a>(
    tensors: impl Iterator<Item = (&'a str, &'a [usize], &'a [f32])>,
) -> Result<Vec<u8>> {
    let mut raw: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .map(|(n, s, v)| {
            (
                n.to_string(),
                s.to_vec(),
                v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            )
        })
        .collect();
    raw.sort_by(|a, b| a.0.cmp(&b.0));
    let views = raw
        .iter()
        .map(|(n, s, b)| Ok((n.clone(), TensorView::new(Dtype::F32, s.clone(), b)?)))
        .collect::<std::result::Result<Vec<_>, safetensors::SafeTensorError>>()
        .map_err(|e| NnError::InvalidData {
            reason: format!("safetensors: {e}"),
        })?;
    safetensors::tensor::serialize(views, None).map_err(|e| NnError::InvalidData {
        reason: format!("safetensors: {e}"),
    })
}

/// Parse a safetensors buffer, requiring exactly the names and shapes of `expected`,
/// dtype f32 and finite values; the tensors come back in `expected`'s order.
pub(crate) fn read_safetensors(
    bytes: &[u8],
    expected: &[(String, Vec<usize>)],
) -> Result<Vec<NamedTensor>> {
    let bad = |reason: String| NnError::InvalidData { reason };
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| bad(format!("not a valid safetensors file: {e}")))?;
    let mut names: Vec<&str> = st.names();
    names.sort_unstable();
    let want: BTreeMap<&str, &Vec<usize>> = expected.iter().map(|(n, s)| (n.as_str(), s)).collect();
    for n in &names {
        if !want.contains_key(n) {
            return Err(bad(format!(
                "unexpected tensor {n:?} (does the config match?)"
            )));
        }
    }
    let mut out = Vec::with_capacity(expected.len());
    for (name, shape) in expected {
        let view = st
            .tensor(name)
            .map_err(|_| bad(format!("missing tensor {name:?}")))?;
        if view.dtype() != Dtype::F32 {
            return Err(bad(format!(
                "{name}: dtype {:?}, expected F32",
                view.dtype()
            )));
        }
        if view.shape() != shape.as_slice() {
            return Err(bad(format!(
                "{name}: shape {:?}, expected {shape:?}",
                view.shape()
            )));
        }
        let vals: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(i) = vals.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("{name}: non-finite value at flat index {i}")));
        }
        out.push((name.clone(), shape.clone(), vals));
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn tiny() -> CnnConfig {
        CnnConfig {
            window: 64,
            context: 128,
            layers: 3,
            channels: 8,
            ..CnnConfig::paper()
        }
    }

    #[test]
    fn init_holds_exactly_the_expected_tensors() {
        let cfg = tiny();
        let w = CnnWeights::init(&cfg, 1).unwrap();
        let names: Vec<(String, Vec<usize>)> = w
            .iter()
            .map(|(n, s, _)| (n.to_string(), s.to_vec()))
            .collect();
        assert_eq!(names, expected_tensors(&cfg).unwrap());
    }

    #[test]
    fn refuses_missing_extra_misshaped_and_non_finite() {
        let cfg = tiny();
        let w = CnnWeights::init(&cfg, 1).unwrap();
        let all = || {
            w.iter()
                .map(|(n, s, v)| (n.to_string(), s.to_vec(), v.to_vec()))
                .collect::<Vec<_>>()
        };
        let mut missing = all();
        missing.pop();
        assert!(CnnWeights::new(&cfg, missing).is_err());
        let mut extra = all();
        extra.push(("bogus".into(), vec![1], vec![0.0]));
        assert!(CnnWeights::new(&cfg, extra).is_err());
        let mut shape = all();
        let conv = shape.iter().position(|t| t.1.len() == 3).unwrap();
        shape[conv].1 = vec![shape[conv].2.len()];
        assert!(CnnWeights::new(&cfg, shape).is_err());
        let mut nan = all();
        nan[0].2[3] = f32::NAN;
        let e = CnnWeights::new(&cfg, nan).unwrap_err().to_string();
        assert!(e.contains("flat index 3"), "{e}");
        let mut twice = all();
        twice.push(twice[0].clone());
        assert!(CnnWeights::new(&cfg, twice).is_err());
    }

    #[test]
    fn safetensors_round_trip_and_truncation() {
        let cfg = tiny();
        let w = CnnWeights::init(&cfg, 3).unwrap();
        let bytes = w.to_safetensors().unwrap();
        assert_eq!(CnnWeights::from_safetensors(&cfg, &bytes).unwrap(), w);
        assert!(CnnWeights::from_safetensors(&cfg, &bytes[..bytes.len() - 4]).is_err());
        let other = CnnConfig {
            channels: 4,
            ..tiny()
        };
        assert!(CnnWeights::from_safetensors(&other, &bytes).is_err());
    }
}
