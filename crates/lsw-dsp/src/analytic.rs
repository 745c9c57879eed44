//! The analytic signal: per-block FFT Hilbert transform (as in the paper) and a streaming form without block-edge artefacts; envelope and phase.
