//! Validation of the model against recordings (skeleton; see issue 6).
