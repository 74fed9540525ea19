//! The font of every plot the tools draw (`identify --plot`, `validate --report`):
//! DejaVu Sans (Bitstream Vera licence, `figure/assets/DejaVuSans-LICENSE.txt`),
//! embedded in the binary and registered with plotters' `ab_glyph` renderer. Plotters
//! panics on text when no font backend is available, and the lab's machines and CI
//! have no guaranteed system fonts.

use plotters::style::FontStyle;
use std::sync::Once;

/// The family name to draw text with once [`register`] has run.
pub const FAMILY: &str = "sans-serif";

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the embedded font as [`FAMILY`] (once per process).
pub fn register() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid; a failure would show as missing text, not a crash.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}
