//! Identification of component parameters from recordings (skeleton; see issue 5).
