"""armguard's top layer: scenarios as data, runner, benchmark, report and the CLI."""
