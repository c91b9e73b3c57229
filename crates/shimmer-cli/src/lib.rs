//! The library side of the `shimmer` command: the parts that the binary (`src/main.rs`)
//! shares with fuzz targets (`fuzz/` at the repository root) and tests, so that these can
//! call the command's own parsers directly: the `shimmer eval` manifest
//! ([`eval::manifest::parse_manifest`]), the annotation server's request bodies
//! ([`annotate::model::parse_save`]), and the modules those need ([`common`] for the
//! bad-input error, [`simulate`] for the scene and turbulence options a manifest names).
//!
//! Everything else of the command stays in the binary. The binary imports these modules at
//! its root, so its subcommands name them as before (`crate::common`, `crate::simulate`).

pub mod common;
pub mod simulate;

/// `shimmer annotate`'s model (the server lives in the binary).
pub mod annotate {
    pub mod model;
}

/// `shimmer eval`'s manifest (the runner lives in the binary).
pub mod eval {
    pub mod manifest;
}
