"""The SMAC rover testbed: MuJoCo simulation, terrains, sensors, runner, metrics and CLI."""
