//! Typed observation views of the built-in tasks, for native builds of reward sources.
//!
//! Each file is generated from the task's observation spec (`sdkre task show TASK --view`); a test
//! in the host crate fails when a file here no longer matches its task.
