//! Scene description (`scene.toml`), its validation and typed errors.
