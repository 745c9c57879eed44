//! Spectral estimates: Welch PSD, transfer-function estimates from an excitation and a recording, and carrier selection.
