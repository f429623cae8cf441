//! Small helpers with no SD-KRE concepts of their own, shared by the parts of sdkre.

pub mod atomic;
pub mod config;
pub(crate) mod hash;
pub(crate) mod scan;
pub mod stop;
