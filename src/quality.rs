//! Quality report of a mesh: counts, measures, angles, aspect ratios.
