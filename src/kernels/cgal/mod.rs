//! CGAL backend (being written).
