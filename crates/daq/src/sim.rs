//! The simulated board (placeholder until the sim lands).
