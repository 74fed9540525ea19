//! Circuits assembled from the components: the DEHA bench (MODEL.md §1) and the
//! four identification benches (MODEL.md §7).

pub mod deha;
pub mod flow_bench;
pub mod friction_bench;
pub mod leakage_bench;
pub mod timing_bench;

pub use deha::DehaBench;
