//! Circuits assembled from the components: the DEHA bench (MODEL.md §1) and the
//! four identification benches (MODEL.md §7), and the two comparison actuators of
//! MODEL.md §8 (SHA, EHA) with their energy books.

pub mod books;
pub mod comparison;
pub mod deha;
pub mod eha;
pub mod flow_bench;
pub mod friction_bench;
pub mod leakage_bench;
pub mod sha;
pub mod timing_bench;

pub use deha::DehaBench;
