//! # ba-core
//!
//! The numerical core of bacal: rotations, camera models with hand-written Jacobians,
//! initialisation, the sparse Levenberg–Marquardt engine, statistics and file formats.
//! Conventions (frames, units, parameter orders, Jacobian layout) are written down once, in
//! [`conventions`].
//!
//! The library never prints: progress goes out through callbacks, failures through [`Error`].

pub mod calib;
pub mod camera;
pub mod conventions;
pub mod detect;
pub mod diff;
pub mod error;
pub mod geometry;
pub mod init;
pub mod io;
pub mod reconstruct;
pub mod sim;
pub mod solver;
pub mod stats;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
pub mod triangulation;
pub mod undistort;

pub use error::{Error, Result};
