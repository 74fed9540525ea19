//! # figure — what every plot of the tools shares
//!
//! - [`font`]: the font embedded in the binaries, so text renders without system fonts.
//! - [`axis`]: padded data ranges, plotters' tick step and tick labels.

pub mod axis;
pub mod font;
