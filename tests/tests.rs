//! End-to-end tests over the binaries: each runs a tool in a temporary folder and checks its
//! files by value (never byte for byte, except where reproducibility itself is the claim).

mod util;

mod allan;
mod architecture;
mod bad_input;
mod baseline;
mod evaluate;
mod fuse;
mod generalize;
mod import;
mod milps;
mod pipeline;
mod regression;
mod row_groups;
mod simulate;
mod start;
mod sync;
