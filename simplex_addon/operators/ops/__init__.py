"""The operators, one module a task: convert, solve and fit, morph, contours, joints, topology."""
