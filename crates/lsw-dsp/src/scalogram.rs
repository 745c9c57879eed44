//! Continuous wavelet transform with a complex Morlet wavelet, computed through the FFT.
