//! FFI bindings to comedilib (skeleton; see issue 7).
