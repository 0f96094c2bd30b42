//! TetGen backend (being written).
