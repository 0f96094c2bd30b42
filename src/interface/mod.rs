//! Between components: the criterion field, its zero level (marching squares) and the
//! hole-cutting region D (thesis §2.1.3).

pub mod region;

pub use region::HoleRegion;
