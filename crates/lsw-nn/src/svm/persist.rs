//! Saving and loading a trained [`Svm`] as JSON (the serde form of the struct), with
//! consistency checks on load.

use super::Svm;
use crate::error::{NnError, Result};

impl Svm {
    /// Save as JSON.
    ///
    /// # Errors
    /// I/O or JSON errors.
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        let s = serde_json::to_string(self).map_err(|e| NnError::Json {
            path: path.into(),
            cause: e,
        })?;
        crate::checkpoint::write_file(path, s.as_bytes())
    }

    /// Load from JSON, checking consistency.
    ///
    /// # Errors
    /// I/O, JSON, or inconsistent dimensions / non-finite values.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let s = std::fs::read_to_string(path).map_err(|e| NnError::io(path, e))?;
        let m: Self = serde_json::from_str(&s).map_err(|e| NnError::Json {
            path: path.into(),
            cause: e,
        })?;
        let d = m.standardizer.mean().len();
        let ok = m.standardizer.std().len() == d
            && m.support.len() == m.coef.len()
            && m.support
                .iter()
                .all(|r| r.len() == d && r.iter().all(|v| v.is_finite()))
            && m.coef
                .iter()
                .chain([&m.rho, &m.gamma, &m.c])
                .all(|v| v.is_finite())
            && m.standardizer
                .std()
                .iter()
                .all(|v| v.is_finite() && *v > 0.0);
        if !ok {
            return Err(NnError::checkpoint(
                path,
                "inconsistent SVM model (dimensions or non-finite values)",
            ));
        }
        Ok(m)
    }
}
