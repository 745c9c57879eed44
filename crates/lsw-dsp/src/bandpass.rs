//! Band-pass filters around the carrier: Butterworth designs as cascades of second-order sections, streaming and zero-phase.
