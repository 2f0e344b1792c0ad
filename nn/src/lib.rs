//! The network pieces both trained networks share (the You2Me model in `you2me-model`,
//! DeconvNet in `you2me-deconvnet`): Adam on plain vectors ([`optim`]) and safetensors files
//! whose bytes depend only on their content ([`store`]).
//!
//! It depends on `you2me-core` and candle alone; it knows nothing of methods, sequences or
//! scoring, so the two networks can share it without depending on each other.

pub mod error;
pub mod optim;
pub mod store;

pub use error::NnError;
pub use optim::{Adam, AdamSettings};
