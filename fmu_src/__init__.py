"""FMI 2.0 co-simulation FMUs (pythonfmu) over the guard library, and an fmpy master."""
