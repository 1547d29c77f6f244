//! Rhythmic DMP core (Table I).
