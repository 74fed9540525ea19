//! CAN protocol of the valve booster boards (skeleton; see issue 7).
