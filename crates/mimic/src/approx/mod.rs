//! Function approximators: tabular, linear in features, neural.
