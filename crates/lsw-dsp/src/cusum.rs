//! Two-sided CUSUM change detection (Page), batch and streaming.
