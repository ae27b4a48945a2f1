//! Frames and tiles spread over processes the way job runners spread them, without a
//! cluster: animation shards and resumed runs (`frames`), bands of a still and their merge
//! (`tiles`), and the job files under assets/jobs (`jobs`, with the YAML reader `yaml`).

#[path = "../common/mod.rs"]
mod common;
mod frames;
mod jobs;
mod tiles;
mod yaml;
