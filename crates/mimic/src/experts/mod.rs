//! Experts that label the states a learner visits.
