"""Methods people would use instead of the interval guard, behind the same interface."""
